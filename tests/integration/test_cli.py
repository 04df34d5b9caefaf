"""The CLI contract of docs/contracts.md: every command has --help and exits 0 on it; errors are one line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

APOGEE = Path(sys.executable).with_name("apogee")
COMMANDS = ["demo", "serve", "replay", "estimate", "simulate", "import", "calibrate"]


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    exe = [str(APOGEE)] if APOGEE.exists() else [sys.executable, "-m", "server.cli.main"]
    return subprocess.run(
        [*exe, *args], capture_output=True, text=True, timeout=timeout, env={**os.environ, "NO_COLOR": "1"}
    )


def test_top_level_help_lists_every_command() -> None:
    result = run_cli("--help")
    assert result.returncode == 0
    for command in COMMANDS:
        assert command in result.stdout


@pytest.mark.parametrize("command", COMMANDS)
def test_each_command_has_help(command: str) -> None:
    result = run_cli(command, "--help")
    assert result.returncode == 0, result.stderr
    assert f"apogee {command}" in result.stdout


def test_unknown_command_is_a_usage_error() -> None:
    result = run_cli("launch")
    assert result.returncode == 2
    assert "invalid choice" in result.stderr
