"""The thin CLI: one-line errors without traceback, --json output, group help."""

import json
import subprocess
import sys

import pytest

from translucency import cli
from translucency.errors import StimulusError


def _fake_command(top, groups):
    def ok(args):
        return {"value": 3, "_hidden": "x"}

    def bad(args):
        raise StimulusError("materials.csv row 2: albedo=1.5 is out of range [0, 1]")

    cli.add_command(top, "fake-ok", ok, "test")
    cli.add_command(top, "fake-bad", bad, "test")
    cli.add_command(top, "fake-text", ok, "test", text=lambda result: f"value is {result['value']}")


@pytest.fixture
def parser_with_fakes():
    """The real command tree with the two fake commands added: handed to ``cli.main(parser=)``."""
    parser = cli.build_parser()
    top = next(a for a in parser._actions if a.dest == "command")
    _fake_command(top, {})
    return parser


def test_json_output_hides_private_keys(parser_with_fakes, capsys):
    assert cli.main(["fake-ok", "--json"], parser=parser_with_fakes) == 0
    assert json.loads(capsys.readouterr().out) == {"value": 3}


def test_a_commands_text_is_printed_and_json_stays_the_mapping(parser_with_fakes, capsys):
    assert cli.main(["fake-text"], parser=parser_with_fakes) == 0
    assert capsys.readouterr().out == "value is 3\n"
    assert cli.main(["fake-text", "--json"], parser=parser_with_fakes) == 0
    assert json.loads(capsys.readouterr().out) == {"value": 3}
    assert cli.main(["fake-ok"], parser=parser_with_fakes) == 0  # no text: a line per public key
    assert capsys.readouterr().out == "value: 3\n"


def test_translucency_error_is_one_line_and_exit_1(parser_with_fakes, capsys):
    assert cli.main(["fake-bad"], parser=parser_with_fakes) == 1
    err = capsys.readouterr().err
    assert err == "translucency: materials.csv row 2: albedo=1.5 is out of range [0, 1]\n"


def test_module_entry_point_and_group_without_subcommand():
    out = subprocess.run([sys.executable, "-m", "translucency", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "render" in out.stdout and "manifold" in out.stdout
    grp = subprocess.run([sys.executable, "-m", "translucency", "study"], capture_output=True, text=True)
    assert grp.returncode == 2 and "usage" in grp.stderr
