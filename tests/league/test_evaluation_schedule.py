"""Uniform and bandit payoff-sampling schedules (league.evaluation_schedule): the stopping bound by hand, fewer samples for the bandit."""

from __future__ import annotations

import numpy as np
import pyspiel
import pytest

from league.errors import LeagueError
from league.evaluation_schedule import evaluate_meta_game, nash_conv_bound, openspiel_sampler

# Matching pennies in the top-left corner, padded with strategies that lose by 0.5 to everything:
# the meta-strategy is (1/2, 1/2, 0, ...) on both sides and most matchups never matter.
SIZE = 6
TRUE = np.full((SIZE, SIZE), 0.0)
TRUE[:2, :2] = [[1.0, -1.0], [-1.0, 1.0]]
TRUE[2:, :] = -0.5  # dominated rows
TRUE[:, 2:] = 0.5  # dominated columns (seat 1 gets -0.5)
TRUE[2:, 2:] = 0.0


def noisy_sampler(i, j, episodes, rng):
    seat0 = TRUE[i, j] + rng.standard_normal(episodes)
    return np.stack([seat0, -seat0], axis=1)


def test_the_bound_is_the_nash_conv_when_the_table_is_exact_and_widens_with_the_intervals():
    row = col = np.array([0.5, 0.5, 0, 0, 0, 0])
    bound, _ = nash_conv_bound(TRUE, np.zeros_like(TRUE), row, col)
    assert bound == pytest.approx(0.0)
    off = np.array([1.0, 0, 0, 0, 0, 0])  # pure heads: the column deviates to tails (gain 1), the row gains 0
    assert nash_conv_bound(TRUE, np.zeros_like(TRUE), off, col)[0] == pytest.approx(1.0)
    half = np.full_like(TRUE, 0.1)
    # Each side's deviation value moves by Σ σ(j)·0.1 = 0.1: the bound grows by 0.2.
    assert nash_conv_bound(TRUE, half, row, col)[0] == pytest.approx(0.2)


def test_both_schedules_stop_at_an_epsilon_equilibrium_and_the_bandit_needs_fewer_samples():
    results = {s: evaluate_meta_game(noisy_sampler, (SIZE, SIZE), s, epsilon=0.2, seed=3) for s in ("uniform", "bandit")}
    for evaluation in results.values():
        assert evaluation.stopped and evaluation.bound <= 0.2
        row, col = evaluation.meta_strategy
        true_nash_conv = (TRUE @ col).max() - (row @ TRUE).min()
        assert true_nash_conv <= 0.2
    assert results["bandit"].samples < 0.5 * results["uniform"].samples
    # Uniform sampling spends equally; the bandit leaves the dominated block near its start.
    counts = results["bandit"].table.count
    assert counts[:2, :2].sum() > counts[2:, 2:].sum()
    assert np.ptp(results["uniform"].table.count) <= 20  # one chunk apart at most


def test_the_budget_stops_a_run_that_cannot_reach_epsilon():
    evaluation = evaluate_meta_game(noisy_sampler, (SIZE, SIZE), "bandit", epsilon=1e-4, budget=2000, seed=0)
    assert not evaluation.stopped and evaluation.samples >= 2000 and evaluation.bound > 1e-4


def test_openspiel_sampler_plays_kuhn_episodes_whose_mean_is_the_exact_value():
    game = pyspiel.load_game("kuhn_poker")
    # Seat 0 always bets or calls (action 1), seat 1 always passes (action 0): seat 0 wins 1 every deal.
    states = {0: set(), 1: set()}

    def walk(state):
        if state.is_terminal():
            return
        if state.is_chance_node():
            for action, _ in state.chance_outcomes():
                walk(state.child(action))
            return
        states[state.current_player()].add(state.information_state_string())
        for action in state.legal_actions():
            walk(state.child(action))

    walk(game.new_initial_state())
    bettor = {key: [0.0, 1.0] for key in states[0]}
    passer = {key: [1.0, 0.0] for key in states[1]}
    sample = openspiel_sampler(game, [bettor], [passer])
    returns = sample(0, 0, 50, np.random.default_rng(0))
    np.testing.assert_array_equal(returns, np.tile([1.0, -1.0], (50, 1)))
    uniform = [{key: [0.5, 0.5] for key in states[p]} for p in (0, 1)]
    mixed = openspiel_sampler(game, [uniform[0]], [uniform[1]])(0, 0, 4000, np.random.default_rng(1))
    assert abs(mixed[:, 0].mean() - 0.125) < 3 * mixed[:, 0].std() / np.sqrt(4000)  # uniform Kuhn: +1/8 for seat 0
    np.testing.assert_array_equal(mixed[:, 0], -mixed[:, 1])


def test_bad_arguments_raise_league_errors():
    with pytest.raises(LeagueError, match="schedule"):
        evaluate_meta_game(noisy_sampler, (2, 2), "greedy", epsilon=0.1)
    with pytest.raises(LeagueError, match="epsilon"):
        evaluate_meta_game(noisy_sampler, (2, 2), "uniform", epsilon=0.0)
    with pytest.raises(LeagueError, match="two seats"):
        evaluate_meta_game(noisy_sampler, (2,), "uniform", epsilon=0.1)
