"""`marl eval mdp`: values, policies and summaries of one-player MDPs, and one-line errors (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from games.mdp_solvers import METHODS
from marl.cli.eval_mdp import METHODS as CLI_METHODS

if TYPE_CHECKING:
    from tests.cli.conftest import CLI

# The hand-solved MDP of tests/games/test_mdp_solvers.py (derivation there), γ = 0.9: V* = (14.4, 20, −5, 0),
# π*(A) = risky, and the uniform policy is worth 14 in A.
TINY = {
    "gamma": 0.9,
    "players": ["agent_0"],
    "action_names": [["safe/cash/pay", "risky"]],
    "states": [
        {"name": "A", "rewards": [[1.0, 0.0]], "transitions": [[1, 0, 0, 0], [0, 0.8, 0, 0.2]]},
        {"name": "B", "rewards": [[20.0]], "transitions": [[0, 0, 0, 1]]},
        {"name": "C", "rewards": [[-5.0]], "transitions": [[0, 0, 0, 1]]},
        {"name": "T", "terminal": True},
    ],
}
TINY_OPTIMAL = [14.4, 20.0, -5.0, 0.0]


def write(tmp_path: Path, name: str, document: object) -> str:
    path = tmp_path / name
    path.write_text(document if isinstance(document, str) else json.dumps(document), encoding="utf-8")
    return str(path)


def test_the_cli_offers_the_solvers_methods() -> None:
    assert CLI_METHODS == METHODS


def test_frozen_lake_json_has_every_array(cli: CLI) -> None:
    document = cli.json("eval", "mdp", "--game", "gym/FrozenLake-v1", "--theta", "1e-13")
    assert document["game"] == "gym/FrozenLake-v1" and document["method"] == "value-iteration"
    assert document["gamma"] == 1.0 and document["value"] == pytest.approx(14 / 17, abs=1e-9)
    assert len(document["values"]) == len(document["states"]) == 16 and document["states"][0] == "r0c0 S"
    assert document["actions"] == ["left", "down", "right", "up"]
    # The optimal undiscounted policy (holes and the goal have none).
    assert document["greedy"] == [0, 3, 3, 3, 0, None, 0, None, 3, 1, 0, None, None, 2, 1, None]
    assert np.asarray(document["policy"]).shape == (16, 4) and np.asarray(document["q"]).shape == (16, 4)
    assert document["residual"] < 1e-13 and document["error_bound"] is None  # no bound from the residual at γ = 1


def test_methods_agree_on_frozen_lake_8x8(cli: CLI) -> None:
    game = "gym/FrozenLake-v1?map_name=8x8"
    runs = {method: cli.json("eval", "mdp", "--game", game, "--gamma", "0.99", "--theta", "1e-12", "--method", method)
            for method in ("value-iteration", "policy-iteration", "modified-policy-iteration")}
    reference = np.asarray(runs["policy-iteration"]["values"])
    for document in runs.values():
        assert document["gamma"] == 0.99
        np.testing.assert_allclose(document["values"], reference, rtol=0, atol=1e-8)
    assert runs["modified-policy-iteration"]["k"] == 5 and runs["value-iteration"]["k"] is None
    assert runs["policy-iteration"]["iterations"] < 20 and runs["policy-iteration"]["theta"] is None


def test_grid_text_draws_the_map(cli: CLI) -> None:
    code, out, _ = cli("eval", "mdp", "--game", "gym/FrozenLake-v1")
    assert code == 0
    lines = out.splitlines()
    assert lines[0] == "gym/FrozenLake-v1: value iteration, gamma 1, 16 states (5 terminal), 4 actions"
    assert "value at the initial distribution: 0.823529" in out
    start = lines.index(next(line for line in lines if line.startswith("policy (")))
    assert lines[start + 1: start + 5] == ["← ↑ ↑ ↑", "← H ← H", "↑ ↓ ← H", "H → ↓ G"]
    code, out, _ = cli("eval", "mdp", "--game", "gym/CliffWalking-v1", "--method", "policy-iteration")
    assert code == 0 and "↑ C C C C C C C C C C G" in out and "value at the initial distribution: -13.000000" in out


def test_blackjack_text_is_figure_5_2(cli: CLI) -> None:
    code, out, _ = cli("eval", "mdp", "--game", "gym/Blackjack-v1", "--method", "modified-policy-iteration", "--k", "3")
    assert code == 0
    assert "usable ace: S stick, H hit" in out and "no usable ace: S stick, H hit" in out
    assert " 18   H  S  S  S  S  S  S  S  H  H" in out  # soft 18
    assert " 13   H  S  S  S  S  S  H  H  H  H" in out and " 12   H  H  H  S  S  S  H  H  H  H" in out
    assert "hard sums 4-11: hit against every dealer card; a natural: stick" in out


def test_large_state_spaces_are_summarised(cli: CLI) -> None:
    code, out, _ = cli("eval", "mdp", "--game", "gym/Taxi-v3")
    assert code == 0 and "500 states (100 terminal), 6 actions" in out
    assert "value at the initial distribution: 7.930000" in out
    assert "states where it is chosen" in out and "dropoff" in out and "(--json lists every state's value" in out


def test_a_file_mdp_and_its_policy_evaluated(cli: CLI, tmp_path: Path) -> None:
    tiny = write(tmp_path, "tiny.json", TINY)
    code, out, _ = cli("eval", "mdp", "--file", tiny)
    assert code == 0 and "tiny: value iteration, gamma 0.9, 4 states (1 terminal), 2 actions" in out
    assert "3 sweeps (theta 1e-10)" in out and "14.400000" in out and "risky" in out
    optimal = cli.json("eval", "mdp", "--file", tiny)
    assert optimal["values"] == pytest.approx(TINY_OPTIMAL, abs=1e-12)
    # The --json output is a policy file: evaluating the optimal policy gives V* again.
    policy = write(tmp_path, "optimal.json", optimal)
    evaluated = cli.json("eval", "mdp", "--file", tiny, "--method", "policy-evaluation", "--policy", policy,
                         "--theta", "1e-12")
    assert evaluated["values"] == pytest.approx(TINY_OPTIMAL, abs=1e-9) and evaluated["method"] == "policy-evaluation"
    uniform = cli.json("eval", "mdp", "--file", tiny, "--method", "policy-evaluation", "--theta", "1e-12")
    assert uniform["values"][0] == pytest.approx(14.0, abs=1e-9)  # the hand-derived V^uniform(A)


def test_bad_input_is_one_line_and_exit_2(cli: CLI, tmp_path: Path) -> None:
    tiny = write(tmp_path, "tiny.json", TINY)
    wrong_shape = write(tmp_path, "wrong.json", {"policy": [[1.0, 0.0]]})
    no_policy = write(tmp_path, "nopolicy.json", {"profile": []})
    two_players = write(tmp_path, "two.json", {"gamma": 0.9, "states": [
        {"rewards": [[[1.0]], [[-1.0]]], "transitions": [[[0, 1]]]}, {"terminal": True}]})
    cases = [
        (["--game", "matrix/rps"], "matrix/rps has a normal-form model"),
        (["--game", "gym/CartPole-v1"], "gym/CartPole-v1 has none"),
        (["--game", "markov/soccer"], "markov/soccer has 2 players"),
        (["--game", "gym/Taxi-v3?fickle_passenger=true"], "option 'fickle_passenger' has no exact model"),
        (["--game", "gym/FrozenLake-v1?map_name=5x5"], "option 'map_name' must be one of 4x4, 8x8"),
        (["--game", "gym/NoSuch-v0"], "unknown game"),
        (["--file", str(tmp_path / "missing.json")], "missing.json"),
        (["--file", two_players], "has 2 players"),
        (["--file", tiny, "--gamma", "1.5"], "expected a discount in [0, 1]"),
        (["--file", tiny, "--theta", "0"], "expected a finite number > 0"),
        (["--file", tiny, "--k", "0"], "expected a positive integer"),
        (["--file", tiny, "--method", "sarsa"], "invalid choice: 'sarsa'"),
        (["--file", tiny, "--policy", wrong_shape], "--policy is the policy that policy-evaluation evaluates"),
        (["--file", tiny, "--method", "policy-evaluation", "--policy", wrong_shape], "has shape (1, 2), expected (4, 2)"),
        (["--file", tiny, "--method", "policy-evaluation", "--policy", no_policy], "expected a JSON object"),
        (["--file", tiny, "--game", "gym/Taxi-v3"], "not allowed with argument"),
        ([], "one of the arguments --game --file is required"),
    ]
    for argv, needle in cases:
        code, out, err = cli("eval", "mdp", *argv)
        assert code == 2, (argv, out, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, (argv, err)
        assert needle in err, (argv, err)


def test_help_is_light() -> None:
    code = (
        "import sys\n"
        "from marl.cli import build_parser\n"
        "build_parser().parse_args(['eval', 'mdp', '--game', 'gym/FrozenLake-v1'])\n"
        "print(','.join(m for m in ('numpy', 'gymnasium', 'scipy') if m in sys.modules))\n"
    )
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert completed.stdout.strip() == ""


def test_soft_dp_from_the_command_line(cli: CLI) -> None:
    args = ("eval", "mdp", "--game", "gym/FrozenLake-v1", "--gamma", "0.9", "--soft", "--temperature", "0.2")
    runs = {method: cli.json(*args, "--method", method) for method in ("value-iteration", "policy-iteration")}
    assert runs["value-iteration"]["method"] == "soft-value-iteration" and runs["value-iteration"]["temperature"] == 0.2
    np.testing.assert_allclose(runs["value-iteration"]["values"], runs["policy-iteration"]["values"], atol=1e-8)
    hard = cli.json("eval", "mdp", "--game", "gym/FrozenLake-v1", "--gamma", "0.9")
    assert hard["temperature"] is None
    assert all(s >= h - 1e-12 for s, h in zip(runs["value-iteration"]["values"], hard["values"]))
    code, out, _ = cli(*args)
    assert code == 0 and out.splitlines()[0].startswith("gym/FrozenLake-v1: soft value iteration, temperature 0.2")
    code, _, err = cli("eval", "mdp", "--game", "gym/FrozenLake-v1", "--temperature", "0.2")
    assert code == 2 and "add --soft" in err
    code, _, err = cli("eval", "mdp", "--game", "gym/FrozenLake-v1", "--soft", "--method", "modified-policy-iteration")
    assert code == 2 and "no soft version" in err
