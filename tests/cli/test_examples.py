"""The example files that docs/algorithms.md and docs/formats.md document load and solve to the values stated there."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from marl.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_chicken_json_has_three_equilibria_with_the_mixed_one_at_nine_tenths(capsys) -> None:
    result = run_json(capsys, "eval", "nash", "--payoffs", str(EXAMPLES / "chicken.json"), "--all")
    assert result["complete"] and len(result["equilibria"]) == 3
    mixed = [e for e in result["equilibria"] if 0 < e["strategies"][0][0] < 1]
    assert len(mixed) == 1 and mixed[0]["strategies"][0] == pytest.approx([0.9, 0.1])


def test_bimatrix_csv_has_its_single_mixed_equilibrium(capsys) -> None:
    result = run_json(capsys, "eval", "nash", "--payoffs", str(EXAMPLES / "bimatrix.csv"), "--all")
    (equilibrium,) = result["equilibria"]
    assert equilibrium["strategies"][0] == pytest.approx([0.2, 0.8])
    assert equilibrium["strategies"][1] == pytest.approx([0.0, 0.5, 0.5])
    assert equilibrium["payoffs"] == pytest.approx([0.5, 1.8])


def test_zero_sum_csv_is_rps(capsys) -> None:
    result = run_json(capsys, "eval", "nash", "--payoffs", str(EXAMPLES / "zero_sum.csv"))
    assert result["equilibria"][0]["strategies"][0] == pytest.approx([1 / 3] * 3)
    assert result["equilibria"][0]["payoffs"][0] == pytest.approx(0.0, abs=1e-9)


def test_markov_example_is_solved_and_is_a_fixed_point(capsys) -> None:
    from games.markov import MarkovGame

    document = run_json(capsys, "eval", "markov", "--file", str(EXAMPLES / "markov_game.json"))
    game = MarkovGame.from_json(EXAMPLES / "markov_game.json")
    text = json.dumps(document)
    assert "open" in text and "cornered" in text
    from games.markov_solvers import shapley_value_iteration
    from games.nash import zero_sum_lp

    solution = shapley_value_iteration(game, epsilon=1e-10)
    values = solution.values
    for s in range(2):  # the Bellman-Shapley equation holds at every non-terminal state
        q = game.rewards[0, s] + game.gamma * game.transitions[s] @ values
        assert zero_sum_lp(q)[0] == pytest.approx(values[s], abs=1e-8)


def test_elo_example_orders_the_players(capsys) -> None:
    result = run_json(capsys, "eval", "elo", "--results", str(EXAMPLES / "elo_results.json"))
    ratings = result["ratings"]
    assert ratings[0] > ratings[1] > ratings[2]
    assert all(s > 0 for s in result["stddev"])
