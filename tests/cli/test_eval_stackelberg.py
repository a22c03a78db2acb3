"""`marl eval stackelberg` and the `pareto` section of `marl eval nash --json`: values, text, one-line errors."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

if TYPE_CHECKING:
    from tests.cli.conftest import CLI

# Conitzer & Sandholm (2006)'s game as a bimatrix CSV ("row column" per cell): the only Nash
# equilibrium (Up, Left) pays the row player 2; committing to (1/2, 1/2) makes the column player
# answer Right and pays 3.5 (derived in tests/games/test_stackelberg.py).
COMMITMENT_CSV = "2 1, 4 0\n1 0, 3 1\n"


def _csv(tmp_path: Path) -> str:
    path = tmp_path / "commitment.csv"
    path.write_text(COMMITMENT_CSV, encoding="utf-8")
    return str(path)


def test_stackelberg_json_for_either_leader(cli: CLI, tmp_path: Path) -> None:
    payoffs = _csv(tmp_path)
    document = cli.json("eval", "stackelberg", "--payoffs", payoffs)
    assert document["leader"] == 0 and document["follower"] == 1
    assert document["commitment"] == pytest.approx([0.5, 0.5], abs=1e-12)
    assert document["response"] == 1 and document["response_action"] == "a1"
    assert document["leader_payoff"] == pytest.approx(3.5) and document["follower_payoff"] == pytest.approx(0.5)
    assert document["follower_best_responses"] == ["a0", "a1"]
    assert document["pure_commitment"] == {"action": "a1", "response": "a1", "leader_payoff": 3.0}
    assert document["nash"]["leader_payoffs"] == [pytest.approx(2.0)]
    assert document["commitment_gain"] == pytest.approx(1.5)
    # The column player leading: the row player always answers Up, so the best is Left, payoff 1.
    document = cli.json("eval", "stackelberg", "--payoffs", payoffs, "--leader", "1")
    assert document["leader"] == 1 and document["commitment"] == pytest.approx([1.0, 0.0], abs=1e-12)
    assert document["leader_payoff"] == pytest.approx(1.0) and document["follower_payoff"] == pytest.approx(2.0)
    assert document["response_values"] == {"a0": pytest.approx(1.0), "a1": None}


def test_stackelberg_text_output(cli: CLI, tmp_path: Path) -> None:
    code, out, err = cli("eval", "stackelberg", "--payoffs", _csv(tmp_path))
    assert code == 0, err
    assert "strong Stackelberg equilibrium, leader player_0, follower player_1" in out
    assert "leader commits to: a0 0.5, a1 0.5" in out
    assert "follower responds: a1 (best responses: a0, a1)" in out
    assert "payoffs: leader 3.5, follower 0.5" in out
    assert "best pure commitment: a1, answered by a1: leader 3" in out
    assert "commitment gains 1.5" in out


def test_stackelberg_zero_sum_is_the_value(cli: CLI) -> None:
    # Biased RPS: value 0, the leader's maximin (1/16, 5/8, 5/16), compared with the LP's value.
    document = cli.json("eval", "stackelberg", "--game", "matrix/biased_rps")
    assert document["leader_payoff"] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(document["commitment"], [1 / 16, 5 / 8, 5 / 16], atol=1e-9)
    assert document["nash"]["method"] == "lp" and document["nash"]["leader_payoffs"] == [pytest.approx(0.0, abs=1e-9)]


def test_nash_json_has_a_pareto_section(cli: CLI) -> None:
    document = cli.json("eval", "nash", "--game", "matrix/prisoners_dilemma", "--method", "pure")
    pareto = document["pareto"]
    assert [p["actions"] for p in pareto["optimal_profiles"]] == [
        ["cooperate", "cooperate"], ["cooperate", "defect"], ["defect", "cooperate"]
    ]
    (defect,) = pareto["equilibria"]
    assert defect["payoffs"] == [1.0, 1.0]
    assert defect["efficient_among_pure"] is False and defect["efficient_among_mixed"] is False
    assert defect["dominated_by"] == {"profile": [0, 0], "actions": ["cooperate", "cooperate"], "payoffs": [5.0, 5.0]}
    document = cli.json("eval", "nash", "--game", "matrix/battle_of_sexes", "--method", "pure")
    assert [e["efficient_among_mixed"] for e in document["pareto"]["equilibria"]] == [True, True]
    assert len(document["pareto"]["optimal_profiles"]) == 2
    code, out, _ = cli("eval", "nash", "--game", "matrix/prisoners_dilemma", "--method", "pure")
    assert code == 0
    assert "Pareto efficient (among pure / mixed outcomes): #1 no/no; 3 of 4 pure profiles are Pareto optimal" in out


def test_stackelberg_bad_input_is_one_line_and_exit_2(cli: CLI, tmp_path: Path) -> None:
    three = tmp_path / "three.npy"
    np.save(three, np.zeros((3, 2, 2, 2)))
    cases = {
        ("--payoffs", str(three)): "needs a two-player game",
        ("--game", "matrix/rps", "--leader", "2"): "invalid choice",
        ("--game", "openspiel/kuhn_poker"): "extensive-form",
        ("--game", "markov/soccer"): "Markov game",
        ("--game", "matrix/nope"): "matrix/nope",
    }
    for argv, expected in cases.items():
        code, out, err = cli("eval", "stackelberg", *argv)
        assert code == 2, (argv, out, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, (argv, err)
        assert expected in lines[0], (argv, err)
