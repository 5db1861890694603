"""CLI: version, help with examples on every command, one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ehafdd import __version__
from ehafdd.cli import build_parser, main


def _subcommands() -> list[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sorted(sub.choices)


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"ehafdd {__version__}"


@pytest.mark.parametrize("command", _subcommands())
def test_every_command_has_help_with_examples(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "Examples:" in out and f"ehafdd {command.split()[0]}" in out


def test_steady_state_json_lumped_matches_table_4_1(capsys):
    rc = main(
        [
            "steady-state",
            "--speed",
            "94.25",
            "--leak-volts",
            "10",
            "--friction-volts",
            "0",
            "--plant",
            "lumped",
            "--json",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["velocity_m_s"] == pytest.approx(0.0317, rel=0.04)  # Table 4-1, 10 V
    assert out["delta_p_pa"] == pytest.approx(0.3601e6, rel=0.05)  # Table 4-2, 0 V


def test_user_errors_are_one_line_exit_2():
    cmds = [
        ["steady-state", "--speed", "94.25", "--leak-volts", "1.9", "--friction-volts", "0", "--plant", "lumped"],
        ["steady-state", "--speed", "abc"],
        ["steady-state", "--speed", "10", "--params", "/nonexistent/params.toml"],
        ["no-such-command"],
    ]
    for cmd in cmds:
        r = subprocess.run([sys.executable, "-m", "ehafdd.cli", *cmd], capture_output=True, text=True)
        assert r.returncode == 2, (cmd, r.stderr)
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
        assert r.stdout == ""
