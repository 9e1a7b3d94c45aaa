"""``craneval --version`` and every command's ``--help``: a description and its exit codes."""
from __future__ import annotations

import importlib.metadata as md

import pytest

from harness.cli.help import exit_codes
from harness.cli.main import build_parser, main

COMMANDS = sorted(build_parser()._subparsers._group_actions[0].choices)


def test_version_prints_the_installed_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"craneval {md.version('craneval')}"


def test_every_command_is_listed():
    assert {"doctor", "render", "adequacy", "bench", "sweep", "results", "paper", "gate", "report"} <= set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_help_has_a_description_and_the_exit_codes(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    parser = build_parser()._subparsers._group_actions[0].choices[command]
    assert parser.description and len(parser.description.split()) >= 8
    assert parser.description.split()[0] in text
    assert "exit codes:" in text
    for code in exit_codes(command):
        assert f"\n  {code:<3d} " in text.split("exit codes:")[1], (command, code)


def test_gate_and_sweep_document_their_verdict_codes():
    assert set(exit_codes("gate")) == {0, 1, 2, 130}
    assert set(exit_codes("sweep")) == {0, 1, 2, 3, 130}
    assert "regression" in exit_codes("gate")[1]
