"""Shared fixture of the CLI tests: `cli`, which runs `marl` in-process and captures its output."""

from __future__ import annotations

import json
from typing import Any

import pytest

from marl.cli import main


class CLI:
    """Runs `marl ARGV...` through `marl.cli.main`, returning its exit code and captured output."""

    def __init__(self, capsys: pytest.CaptureFixture[str]) -> None:
        self._capsys = capsys

    def __call__(self, *argv: str) -> tuple[int, str, str]:
        """(exit code, stdout, stderr) of one command; argparse's SystemExit becomes its code."""
        try:
            code = main(list(argv))
        except SystemExit as exit_:
            code = int(exit_.code or 0)
        out, err = self._capsys.readouterr()
        return code, out, err

    def json(self, *argv: str) -> Any:
        """The JSON document a command prints with `--json`; fails the test on a non-zero exit."""
        code, out, err = self(*argv, "--json")
        assert code == 0, err
        return json.loads(out)


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> CLI:
    """A `CLI` runner bound to this test's captured output."""
    return CLI(capsys)
