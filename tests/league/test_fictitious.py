"""Fictitious play in blocks (league.fictitious): the same league as one generation per step, only faster."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from league.config import config_from_dict, load_config, with_overrides
from league.errors import LeagueError
from league.fictitious import TIE_TOLERANCE, best_pure_action
from league.loop import League

PRESETS = Path(__file__).resolve().parents[2] / "configs" / "league"


def _league(game: str, generations: int, per_step: int, **options) -> League:
    settings = {"game": game, "meta_solver": "uniform", "generations": generations, "generations_per_step": per_step}
    return League.create(config_from_dict({"league": {**settings, **options}}))


def _state(league: League) -> dict:
    return {
        "generation": league.generation,
        "status": (league.status, league.stop_reason),
        "members": [[(m.id, m.policy, m.copies) for m in p] for p in league.populations],
        "meta_strategy": [m.tolist() for m in league.meta_strategy],
        "rng": league.rng.bit_generator.state,
        "payoffs": league.payoffs.values().tolist(),
        "oracle_jobs": league.counters["oracle_jobs"],
    }


@pytest.mark.parametrize(
    "game, options",
    [
        ("matrix/rps", {"initial_policy": "first_action"}),  # one shared population
        ("matrix/biased_rps", {"initial_policy": "first_action"}),
        ("matrix/biased_rps", {"initial_policy": "uniform"}),  # a mixed initial member
        ("matrix/matching_pennies", {"initial_policy": "first_action"}),  # one population per seat
        ("matrix/battle_of_sexes", {"initial_policy": "uniform"}),  # general-sum, per seat
        ("matrix/shapley", {"initial_policy": "random", "seed": 3}),
    ],
)
def test_blocks_end_where_single_generations_end(game, options):
    single = _league(game, 1200, 1, **options).run()
    blocks = _league(game, 1200, 97, **options).run()
    assert _state(blocks) == _state(single)
    last_single, last_block = single.history[-1], blocks.history[-1]
    assert last_block["nash_conv"] == last_single["nash_conv"]
    np.testing.assert_allclose(last_block["oracle_values"], last_single["oracle_values"], rtol=0, atol=1e-12)
    # One history entry per step: the generic steps that add members, then blocks of at most 97.
    assert len(blocks.history) < len(single.history) / 50
    steps = [b["generation"] - a["generation"] for a, b in zip(blocks.history, blocks.history[1:])]
    assert max(steps) == 97 and all(s >= 1 for s in steps)


def test_a_block_stops_at_the_first_generation_that_reaches_the_target():
    options = {"initial_policy": "first_action", "target_exploitability": 0.02}
    single = _league("matrix/rps", 20000, 1, **options).run()
    blocks = _league("matrix/rps", 20000, 5000, **options).run()
    assert single.stop_reason == blocks.stop_reason == "target_exploitability"
    assert blocks.generation == single.generation
    assert _state(blocks) == _state(single)
    # The generation before it was still above the target.
    assert single.history[-2]["exploitability"] > 0.02 >= blocks.history[-1]["exploitability"]


def test_biased_rps_fsp_preset_reaches_nash_conv_0_01():
    league = League.create(with_overrides(load_config(PRESETS / "biased_rps_fsp.yaml"), {"league.out": None})).run()
    last = league.history[-1]
    assert league.stop_reason == "target_exploitability"
    assert last["nash_conv"] <= 0.01
    # Fictitious play from "rock" is slow here: it first gets there at generation 3,248,999 ...
    assert league.generation == 3_248_999
    assert league.populations[0].copies().sum() == 3_249_000
    # ... and its mixture is then close to the equilibrium (1/16, 5/8, 5/16).
    np.testing.assert_allclose(league.mixture(0), [1 / 16, 10 / 16, 5 / 16], atol=1e-3)
    # Every earlier step ended above the target.
    assert all(e["nash_conv"] > 0.01 for e in league.history[:-1])


def test_a_block_league_resumes_identical(tmp_path):
    config = config_from_dict(
        {"league": {"game": "matrix/biased_rps", "meta_solver": "uniform", "generations": 3000,
                    "generations_per_step": 400, "initial_policy": "first_action"}}
    )
    expected = _state(League.create(config, tmp_path / "whole").run())
    for k in (1, 4, 7):
        out = tmp_path / f"killed-{k}"
        League.create(config, out).run(max_generations=k)
        assert _state(League.load(out).run()) == expected
        assert _state(League.load(out)) == expected


@pytest.mark.parametrize(
    "league",
    [
        {"game": "openspiel/kuhn_poker", "meta_solver": "uniform"},  # not a normal-form game
        {"game": "matrix/rps", "meta_solver": "nash"},  # not fictitious play
        {"game": "matrix/rps", "meta_solver": "uniform", "deduplicate": False},
    ],
)
def test_generations_per_step_elsewhere_is_a_config_error(league, tmp_path):
    config = config_from_dict({"league": {**league, "generations_per_step": 10}})
    with pytest.raises(LeagueError, match="league.generations_per_step: 10 needs fictitious play"):
        League.create(config, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_best_pure_action_breaks_near_ties_towards_the_lowest_index():
    assert best_pure_action([0.3, 0.7, 0.7], 1.0) == 1
    # Round-off below the tolerance is a tie; a real difference is not.
    assert best_pure_action([0.5, 0.5 + TIE_TOLERANCE / 10], 1.0) == 0
    assert best_pure_action([0.5, 0.5 + 1e-9], 1.0) == 1
    # The tolerance scales with the payoffs.
    assert best_pure_action([50.0, 50.0 + 1e-11], 50.0) == 0
