"""UCRL2, R-max and ε-greedy Q-learning on RiverSwim (marl.exploration.optimism), and extended value iteration by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from games.mdp import frozen_lake, river_swim
from marl.errors import ConfigError
from marl.exploration.optimism import (
    UCRL2, EpsilonGreedyQ, RMax, extended_value_iteration, optimal_average_reward, run_mdp,
)


def test_optimal_average_reward_is_the_stationary_reward_of_always_swimming_right():
    game = river_swim()
    result = optimal_average_reward(game)
    assert np.all(result.policy == 1)
    # Independent check: the stationary distribution of the "right" chain, dotted with its rewards.
    chain = game.transitions[:, 1, :]
    eigenvalues, vectors = np.linalg.eig(chain.T)
    stationary = np.real(vectors[:, np.argmin(np.abs(eigenvalues - 1))])
    stationary /= stationary.sum()
    assert result.gain == pytest.approx(float(stationary @ game.rewards[0, :, 1]), abs=1e-8)


def test_extended_value_iteration_moves_mass_to_the_best_state_from_the_worst():
    # One state-action row p̂ = (0.5, 0.5, 0), width 0.4, values u = (0, 1, 2) at the first sweep's
    # end: state 2 gets 0.2, taken from state 0, the worst. A reward width lifts r̂ (capped at 1).
    p_hat = np.zeros((3, 1, 3))
    p_hat[:, 0] = [0.5, 0.5, 0.0]
    r_hat = np.array([[0.0], [0.5], [0.9]])
    result = extended_value_iteration(p_hat, r_hat, p_width=0.4, r_width=0.3, epsilon=1e-9)
    # The optimistic row (0.3, 0.5, 0.2) is the same for every state; the rewards are (0.3, 0.8, 1).
    rewards = np.array([0.3, 0.8, 1.0])
    row = np.array([0.3, 0.5, 0.2])
    u = result.values
    np.testing.assert_allclose(rewards + row @ u - (rewards + row @ u).min(), u, atol=1e-7)
    assert result.gain == pytest.approx(float(row @ rewards), abs=1e-7)  # one recurrent row: gain = p̃ · r̃


def test_ucrl2_widths_are_the_papers():
    agent = UCRL2(num_states=6, num_actions=2, delta=0.1)
    agent.visits[0, 1] = 9
    d_r, d_p = agent.widths(t=100)
    assert d_r[0, 1] == pytest.approx(math.sqrt(7 * math.log(2 * 12 * 100 / 0.1) / 18))
    assert d_p[0, 1] == pytest.approx(math.sqrt(14 * 6 * math.log(2 * 2 * 100 / 0.1) / 9))
    assert d_p[1, 0] == pytest.approx(math.sqrt(14 * 6 * math.log(2 * 2 * 100 / 0.1)))  # N ∨ 1


def test_ucrl2_episodes_end_by_the_doubling_rule():
    agent = UCRL2(num_states=2, num_actions=1)
    rng = np.random.default_rng(0)
    episodes = []
    for _ in range(15):
        agent.act(0, rng)
        agent.observe(0, 0, 0.0, 0)
        episodes.append(agent.episodes)
    # One pair: episodes of 1, 1, 2, 4, 8 steps (each ends when its visits equal the count at its start).
    assert episodes == [1, 2, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 5, 5, 5, 5][:15]


def test_optimistic_learners_reach_the_far_end_where_epsilon_greedy_does_not():
    game = river_swim()
    steps = 30_000
    ucrl = run_mdp(game, UCRL2(6, 2), steps, seed=0)
    rmax = run_mdp(game, RMax(6, 2, m=20), steps, seed=0)
    greedy = run_mdp(game, EpsilonGreedyQ(6, 2), steps, seed=0)
    linear = steps * ucrl.optimal_gain
    assert ucrl.first_visit[-1] >= 0 and rmax.first_visit[-1] >= 0
    assert greedy.first_visit[-1] == -1 and greedy.regret[-1] > 0.95 * linear
    assert rmax.regret[-1] < 0.05 * linear
    assert ucrl.regret[-1] < greedy.regret[-1]
    # UCRL2's regret grows ever more slowly: the last third of the run adds less than the first.
    third = len(ucrl.regret) // 3
    assert ucrl.regret[-1] - ucrl.regret[2 * third] < ucrl.regret[third]


def test_rmax_plans_on_known_pairs_and_values_unknown_ones_at_rmax():
    agent = RMax(num_states=2, num_actions=2, m=2, gamma=0.5)
    for _ in range(2):
        agent.observe(0, 0, 0.25, 1)
    assert agent.known()[0, 0] and agent.plans == 1
    # Q(0, 0) = 0.25 + 0.5 · max Q(1, ·) = 0.25 + 0.5 · 2; the unknown pairs are worth 1/(1 − 0.5) = 2.
    assert agent.q[0, 0] == pytest.approx(1.25)
    np.testing.assert_allclose([agent.q[0, 1], agent.q[1, 0], agent.q[1, 1]], 2.0)


def test_bad_games_and_settings_raise_config_errors():
    with pytest.raises(ConfigError, match="terminal states"):
        run_mdp(frozen_lake(), UCRL2(16, 4), 10)
    with pytest.raises(ConfigError, match="delta"):
        UCRL2(6, 2, delta=0.0)
    with pytest.raises(ConfigError, match="gamma"):
        RMax(6, 2, gamma=1.0)
    with pytest.raises(ConfigError, match="steps"):
        run_mdp(river_swim(), UCRL2(6, 2), 0)


def test_checkpoints_before_the_end_are_recorded_and_the_run_goes_on():
    run = run_mdp(river_swim(), EpsilonGreedyQ(6, 2), 500, seed=1, checkpoints=[100, 200])
    assert run.checkpoints.tolist() == [100, 200] and run.state_visits.sum() == 500
