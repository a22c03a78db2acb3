"""`marl games`: listing, info, seeded play, JSON output, one-line errors with exit 2."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from tests.cli.conftest import CLI


def test_games_list_json(cli: CLI) -> None:
    code, out, _ = cli("games", "list", "--json")
    assert code == 0
    ids = {g["id"] for g in json.loads(out)["games"]}
    assert {"matrix/rps", "openspiel/kuhn_poker", "mpe/simple_spread", "switch_riddle"} <= ids


def test_games_info_with_options(cli: CLI) -> None:
    code, out, _ = cli("games", "info", "openspiel/kuhn_poker", "--option", "players=3", "--json")
    assert code == 0
    info = json.loads(out)
    assert info["players"] == 3 and info["agents"] == ["player_0", "player_1", "player_2"]
    assert info["moves"] == "turn-based" and info["exact_model"] == "openspiel"


def test_games_play_is_seeded_and_correct_for_matching_pennies(cli: CLI) -> None:
    code, out, _ = cli("games", "play", "matrix/matching_pennies", "--episodes", "4000", "--seed", "3", "--json")
    assert code == 0
    first = json.loads(out)
    # uniform play of matching pennies: each player's expected return is 0, payoffs are +-1
    assert abs(first["mean_return"]["player_0"]) < 4 * 1 / 4000**0.5
    assert first["mean_return"]["player_0"] == -first["mean_return"]["player_1"]
    assert first["mean_length"] == 1.0
    _, again, _ = cli("games", "play", "matrix/matching_pennies", "--episodes", "4000", "--seed", "3", "--json")
    assert json.loads(again) == first


def test_games_play_text_output(cli: CLI) -> None:
    code, out, _ = cli("games", "play", "openspiel/kuhn_poker", "--episodes", "20")
    assert code == 0 and "player_0" in out and "mean episode length" in out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["games", "info", "nosuchgame"], "unknown game"),
        (["games", "info", "openspiel/kuhn_pokr"], "openspiel/kuhn_poker"),
        (["games", "play", "matrix/rps", "--episodes", "-1"], "expected a number of episodes in [1, 10000000], got -1"),
        (["games", "play", "matrix/rps", "--episodes", "1e20"], "expected a number of episodes, got '1e20'"),
        (["games", "play", "matrix/rps", "--seed", "-1"], "expected a seed in [0, 2147483647], got -1"),
        (["games", "play", "matrix/rps", "--seed", "2147483648"], "expected a seed in [0, 2147483647], got 2147483648"),
        (["games", "play", "openspiel/connect_four?rows=0"], "parameter 'rows' of OpenSpiel game 'connect_four' is a count"),
        (["games", "play", "openspiel/connect_four?rows=101"], "must be <= 100, got 101"),
        (["games", "info", "openspiel/kuhn_poker?players=abc"], "players"),
        (["games", "play", "openspiel/goofspiel?num_cards=0"], "'num_cards' of OpenSpiel game 'goofspiel' is a count"),
        (["games", "play", "openspiel/liars_dice?numdice=0"], "'numdice' of OpenSpiel game 'liars_dice' is a count"),
        (["games", "play", "matrix/rps", "--option", "rounds=x"], "must be int"),
        (["games", "play", "matrix/rps", "--option", "bogus=1"], "no option 'bogus'"),
        (["games", "play", "openspiel/kuhn_poker", "--option", "players=x"], "players"),
    ],
)
def test_bad_input_is_one_line_exit_2(cli: CLI, argv: list[str], needle: str) -> None:
    code, out, err = cli(*argv)
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert needle in err and "Traceback" not in err


def test_console_script_help_is_fast_and_lazy() -> None:
    # `marl --help` must not import torch, ray, pyspiel or pettingzoo.
    code = (
        "import sys; from marl.cli import build_parser; build_parser();"
        "heavy = [m for m in ('torch', 'ray', 'pyspiel', 'pettingzoo', 'scipy', 'pygambit') if m in sys.modules];"
        "print(heavy)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"
