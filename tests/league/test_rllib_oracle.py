"""league.rllib_oracle: option validation, and an RLlib PPO response that joins a league (run as Ray tasks)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import ray

from league.config import load_config, with_overrides
from league.errors import LeagueConfigError
from league.loop import League
from league.rllib_oracle import TablePolicy, options_from_dict

ROOT = Path(__file__).resolve().parents[2]
PRESET = ROOT / "configs" / "league" / "kuhn_psro_rllib.yaml"


def test_options_are_validated_with_their_key_path():
    assert options_from_dict({"iterations": 3}).iterations == 3
    with pytest.raises(LeagueConfigError, match=r"^rllib.iteratons: unknown key.*did you mean 'iterations'"):
        options_from_dict({"iteratons": 3})
    with pytest.raises(LeagueConfigError, match=r"^rllib.lr"):
        options_from_dict({"lr": "fast"})
    with pytest.raises(LeagueConfigError, match=r"rllib.minibatch_size"):
        options_from_dict({"train_batch_size": 100, "minibatch_size": 200})
    with pytest.raises(LeagueConfigError, match=r"rllib.hidden"):
        options_from_dict({"hidden": [0]})
    with pytest.raises(LeagueConfigError, match=r"^rllib.num_epochs"):
        League(with_overrides(load_config(PRESET), {"rllib.num_epochs": 0}))  # checked when the league is built


def test_table_policy_plays_its_rows():
    from league.payoffs import exact_model
    from games.extensive import enumerate_info_states

    game = exact_model("openspiel/kuhn_poker")
    states = enumerate_info_states(game)[1]
    table = {key: [1.0, 0.0] if i % 2 else [0.25, 0.75] for i, (key, _, _) in enumerate(states)}
    policy = TablePolicy(game, 1, table)
    obs = np.stack([o for _, o, _ in states])
    np.testing.assert_array_equal(policy.action_probabilities(obs), np.asarray([table[k] for k, _, _ in states]))
    actions = policy.act(np.repeat(obs[:1], 4000, axis=0), rng=np.random.default_rng(0))
    assert abs(actions.mean() - 0.75) < 0.03


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
    yield
    ray.shutdown()


def test_an_rllib_ppo_response_joins_the_league_through_ray_tasks(local_ray, tmp_path):
    from marl.executors.ray import RayExecutor

    config = with_overrides(load_config(PRESET), {"league.generations": 1, "rllib.iterations": 3,
                                                  "rllib.train_batch_size": 500})
    league = League.create(config, tmp_path / "league", RayExecutor())
    league.run()
    assert league.generation == 1 and [len(p) for p in league.populations] == [2, 2]
    first, second = league.history
    assert first["exploitability"] == pytest.approx(11 / 24)  # the uniform profile
    assert second["exploitability"] < first["exploitability"]
    for population in league.populations:
        member = population[1]
        league.game.check_policy(population.seats[0], member.policy, member.id)  # a valid table of its seat
        assert member.info["learner"] == "rllib_ppo" and member.info["episodes"] > 0
        # The exact best response is the ceiling (gap >= 0); the uniform policy's own gap against
        # uniform is 0.5 + 1/18 (seat 0), so three short PPO iterations must have learned something.
        assert -1e-12 <= member.info["oracle_gap"] < 0.25
    # The responses' exact values are those of the payoff table (new member vs the uniform member).
    values = league.payoffs.values()
    assert second["oracle_values"][0] == pytest.approx(values[0][1, 0])
    assert second["oracle_values"][1] == pytest.approx(values[1][0, 1])
