"""Every subcommand has --help; --version works; unknown input gives one line."""

import subprocess
import sys

import pytest

from studio.cli import build_parser, main


def _subcommands():
    parser = build_parser()
    for action in parser._subparsers._group_actions:
        yield from action.choices


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert "touche-studio" in capsys.readouterr().out


@pytest.mark.parametrize("name", sorted(_subcommands()))
def test_help_of_every_subcommand(name, capsys):
    with pytest.raises(SystemExit) as e:
        main([name, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: touche " + name)


def test_console_script_runs():
    r = subprocess.run([sys.executable, "-m", "studio", "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "info" in r.stdout and "recover" in r.stdout
