"""Best responses of sampled chance trees and walk evaluations (league.sampled_response), on Kuhn and Leduc poker."""

from __future__ import annotations

import numpy as np
import pytest

from games.errors import SolverError
from games.extensive import exploitability, uniform_table
from league.approx_exploitability import ApproximateConfig, approximate_exploitability, exact_values
from league.payoffs import exact_model, sequence_form
from league.players import TablePlayer
from league.sampled_response import ChanceSample, sampled_best_response, walk_returns

KUHN = "openspiel/kuhn_poker"
LEDUC = "openspiel/leduc_poker"


def _random_table(game, seed: int) -> dict:
    """A fixed random policy over every information state of `game` (both seats)."""
    form = sequence_form(game)
    rng = np.random.default_rng(seed)
    table = {}
    for seat in range(form.num_players):
        for key, legal in zip(form.keys[seat], form.legal[seat]):
            row = rng.random(form.num_actions) * legal
            table[key] = (row / row.sum()).tolist()
    return table


def _response_value(game, table: dict, seat: int, response) -> float:
    """The exact value of `seat` playing `response` (one-hot where it has an action) against `table`."""
    num_actions = game.num_distinct_actions()
    own = {key: ([1.0 if a == response.actions[key] else 0.0 for a in range(num_actions)]
                 if key in response.actions else row) for key, row in table.items()}
    return exact_values(game, [own if s == seat else table for s in range(game.num_players())])[seat]


@pytest.mark.parametrize("seat", [0, 1])
def test_many_deals_give_the_exact_best_response(seat):
    game = exact_model(KUHN)
    table = _random_table(game, 1)
    exact = exploitability(game, table)
    player = TablePlayer(table, game.num_distinct_actions())
    others = [None if s == seat else player for s in range(2)]
    found = sampled_best_response(game, seat, others, 10**9, [7, seat], fallback=player)
    # Kuhn's 6 deals each reach every history; 10^9 deals leave frequencies within about 1e-4 of 1/6.
    assert found.information_states == 6 and found.nodes == 58
    assert _response_value(game, table, seat, found.response) == pytest.approx(exact.best_response_values[seat], abs=1e-12)
    assert found.sampled_value == pytest.approx(exact.best_response_values[seat], abs=1e-3)
    # Seat 0 decides at most twice on a path, seat 1 once: iteration d fixes decisions d from the end.
    assert found.iterations <= (3 if seat == 0 else 2)


def test_few_deals_still_give_a_policy_no_better_than_the_best_response():
    game = exact_model(LEDUC)
    table = uniform_table(game)
    exact = exploitability(game, table)
    player = TablePlayer(table, game.num_distinct_actions())
    found = sampled_best_response(game, 0, [None, player], 3, [0], fallback=player)
    value = _response_value(game, table, 0, found.response)
    # Three deals reach few of seat 0's 468 information states; the rest keep the fallback (uniform).
    assert found.information_states < 468
    assert value <= exact.best_response_values[0] + 1e-12
    assert exact.values[0] < value  # still a gain over uniform play where the three deals taught it


def test_chance_splits_are_multinomial_and_repeatable():
    game = exact_model(LEDUC)
    root = game.new_initial_state()
    split = ChanceSample(6000, [3], 10**6).split(root, 6000)
    assert sum(c for _, c in split) == 6000 and len(split) == 6
    assert all(abs(c - 1000) < 200 for _, c in split)
    assert split == ChanceSample(6000, [3], 10**6).split(root, 6000)
    assert split != ChanceSample(6000, [4], 10**6).split(root, 6000)


def test_walk_values_are_unbiased_and_paired_by_stream():
    game = exact_model(KUHN)
    table = _random_table(game, 2)
    players = [TablePlayer(table, game.num_distinct_actions())] * 2
    truth = exact_values(game, [table, table])[0]
    few = walk_returns(game, 0, players, 400, 5, [1])  # 5 deals per replicate: each replicate is noisy
    assert np.std(few) > 0.05
    assert np.mean(few) == pytest.approx(truth, abs=4 * np.std(few) / np.sqrt(len(few)))
    assert np.array_equal(few, walk_returns(game, 0, players, 400, 5, [1]))
    assert not np.array_equal(few, walk_returns(game, 0, players, 400, 5, [2]))
    many = walk_returns(game, 0, players, 2, 10**9, [1])
    assert many == pytest.approx([truth, truth], abs=1e-3)


def test_a_walk_past_the_node_limit_is_refused():
    game = exact_model(LEDUC)
    players = [TablePlayer(uniform_table(game), game.num_distinct_actions())] * 2
    with pytest.raises(SolverError, match="passed 500 nodes: the players' tree is too big to enumerate"):
        walk_returns(game, 0, players, 2, 1000, [0], node_limit=500)


def test_sampled_tree_lower_bound_on_leduc_is_below_and_within_five_percent_of_exact():
    game = exact_model(LEDUC)
    table = _random_table(game, 3)
    exact = exploitability(game, table)
    players = [TablePlayer(table, game.num_distinct_actions())] * 2
    config = ApproximateConfig(response="sampled_tree", evaluation="walks", deals=10**7, walk_replicates=4,
                               profile_values="sampled", seeds=1)
    result = approximate_exploitability(game, players, config, seed=1)
    assert result.learner == "sampled_tree" and result.evaluation == f"walks of {10**7} deals"
    assert [s.profile_values for s in result.seats] == ["sampled", "sampled"]
    # The estimate is unbiased (10^7 deals leave a standard error near 3e-4), and the one-sided
    # bound lies below the exact NashConv (as it does with probability 0.95 per seat).
    assert abs(result.nash_conv_estimate - exact.nash_conv) <= 4 * result.nash_conv_stderr
    assert 0.95 * exact.nash_conv <= result.nash_conv_lower_bound <= exact.nash_conv
    assert "best responses of sampled chance trees" in result.describe() and "4 fresh walks of" in result.describe()


def test_sampled_tree_refuses_learner_settings():
    from marl.errors import ConfigError

    with pytest.raises(ConfigError, match="approximate.learner_config: not used by response 'sampled_tree'"):
        ApproximateConfig(response="sampled_tree", learner_config={"gamma": 1.0})
    with pytest.raises(ConfigError, match="approximate.response: unknown value 'tree'"):
        ApproximateConfig(response="tree")



def test_a_league_measures_with_sampled_trees():
    from league.config import config_from_dict
    from league.loop import League

    approximate = {"response": "sampled_tree", "evaluation": "walks", "deals": 10**8, "seeds": 1, "walk_replicates": 4}
    measured = League.create(config_from_dict({"league": {"game": KUHN, "generations": 2}, "exploitability": {
        "method": "approximate", "approximate": approximate}})).run()
    exact = League.create(config_from_dict({"league": {"game": KUHN, "generations": 2}})).run()
    for bound, truth in zip(measured.history, exact.history):
        assert bound["exploitability_bound"].startswith("lower bound (best responses of sampled chance trees")
        assert 0.99 * truth["exploitability"] <= bound["exploitability"] <= truth["exploitability"]
