"""`marl eval exploitability --policy RUN` on a `marl train` checkpoint, and on Markov games."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

import games
from marl.cli import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def kuhn_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "kuhn_ppo"
    argv = [
        "train", str(Path(__file__).resolve().parents[2] / "configs/train/ppo_cartpole.yaml"),
        "--set", "game=openspiel/kuhn_poker", "--set", "num_env_steps=1500", "--set", "eval_every=0",
        "--set", "learner_config.rollout_steps=256", "--out", str(out),
    ]
    assert main(argv) == 0
    return out


def test_checkpoint_exploitability_is_exact_and_matches_the_loaded_policies(kuhn_run: Path, capsys) -> None:
    from games.extensive import exploitability, tabularize
    from marl.train import load_policies

    capsys.readouterr()
    assert main(["eval", "exploitability", "--game", "openspiel/kuhn_poker", "--policy", str(kuhn_run), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    game = games.model("openspiel/kuhn_poker")
    run = load_policies(kuhn_run / "checkpoint.pt")
    direct = exploitability(game, run.policies)
    assert printed["nash_conv"] == pytest.approx(direct.nash_conv, abs=1e-12)
    # the trained policy is not the uniform one, so the figure must differ from 11/12
    assert abs(direct.nash_conv - 11 / 12) > 1e-3
    assert exploitability(game, tabularize(game, run.policies)).nash_conv == pytest.approx(direct.nash_conv, abs=1e-12)


def test_checkpoint_for_another_game_is_refused_in_one_line(kuhn_run: Path, capsys) -> None:
    assert main(["eval", "exploitability", "--game", "openspiel/leduc_poker", "--policy", str(kuhn_run)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "trained on openspiel/kuhn_poker" in err


def test_markov_exploitability_of_uniform_and_of_a_profile_file(tmp_path: Path, capsys) -> None:
    from games.markov_solvers import markov_nash_conv, shapley_value_iteration, uniform_profile

    assert main(["eval", "exploitability", "--game", "markov/grid_game", "--policy", "uniform", "--json"]) == 0
    grid = json.loads(capsys.readouterr().out)
    grid_game = games.model("markov/grid_game")
    assert grid["nash_conv"] == pytest.approx(markov_nash_conv(grid_game, uniform_profile(grid_game)).nash_conv)
    assert grid["nash_conv"] > 0
    soccer = games.model("markov/soccer")
    maximin = shapley_value_iteration(soccer).policies
    path = tmp_path / "soccer_profile.json"
    path.write_text(json.dumps({"profile": [p.tolist() for p in maximin]}))
    assert main(["eval", "exploitability", "--game", "markov/soccer", "--policy", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["nash_conv"] == pytest.approx(0.0, abs=1e-6)
    assert main(["eval", "exploitability", "--game", "markov/soccer", "--policy", "uniform", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["nash_conv"] > 0.1
