"""marl.imitation.maxent_irl: exact occupancies and feature expectations against hand values and Monte Carlo,
the fit closing the feature gap, and the recovered reward's optimal policy matching the expert's on gridworlds."""

from __future__ import annotations

import numpy as np
import pytest

from games.errors import MarkovGameError, SolverError
from games.markov_model import MarkovGame
from games.mdp import cliff_walking, frozen_lake, with_gamma, with_rewards
from games.mdp_solvers import soft_value_iteration, value_iteration
from marl.errors import ConfigError
from marl.imitation.maxent_irl import (
    MaxEntIRLConfig, arrival_features, expert_feature_counts, feature_expectations, maxent_irl, occupancy,
    optimal_action_agreement, sample_trajectories, start_distribution,
)


def expert_policy(game) -> np.ndarray:
    """Uniform over the optimal actions of `game`'s own reward (every action at terminal states)."""
    q = value_iteration(game).q
    best = np.nanmax(q, axis=1, keepdims=True)
    policy = np.where(q >= best - 1e-9, 1.0, 0.0)
    policy[np.asarray(game.terminal)] = 1.0
    return policy / policy.sum(axis=1, keepdims=True)


def live_starts(game) -> np.ndarray:
    live = ~np.asarray(game.terminal)
    return live / live.sum()


def chain() -> MarkovGame:
    """0 -a-> 1 -a-> 2 (terminal), action b stays; γ = 0.5."""
    P = np.zeros((3, 2, 3))
    P[0, 0, 1] = P[1, 0, 2] = 1.0
    P[0, 1, 0] = P[1, 1, 1] = 1.0
    P[2, :, 2] = 1.0
    return MarkovGame(P, np.zeros((1, 3, 2)), gamma=0.5, initial=[1.0, 0.0, 0.0], terminal=[False, False, True])


def test_occupancy_and_feature_counts_by_hand() -> None:
    game = chain()
    always_a = np.array([[1.0, 0.0], [1.0, 0.0], [0.5, 0.5]])
    # s0 at t = 0, s1 at t = 1 (γ¹ = 0.5), then the terminal state, which ends the count.
    np.testing.assert_allclose(occupancy(game, always_a, [1.0, 0.0, 0.0]), [1.0, 0.5, 0.25])
    half = np.array([[0.5, 0.5], [1.0, 0.0], [0.5, 0.5]])
    # d(0) = Σ_t (γ/2)ᵗ = 4/3; d(1) = γ · d(0)/2 = 1/3.
    np.testing.assert_allclose(occupancy(game, half, [1.0, 0.0, 0.0])[:2], [4 / 3, 1 / 3])
    features = arrival_features(game)
    assert np.all(features[2] == 0.0)  # nothing is earned after the end
    # Arriving at s1 from s0 at t = 0, at s2 from s1 at t = 1: μ = (0, 1, 0.5).
    np.testing.assert_allclose(feature_expectations(game, features, always_a, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.5])
    demo = (np.array([0, 1]), np.array([0, 0]))
    np.testing.assert_allclose(expert_feature_counts(game, features, [demo]), [0.0, 1.0, 0.5])
    np.testing.assert_allclose(start_distribution(game, [demo, (np.array([1]), np.array([0]))]), [0.5, 0.5, 0.0])


def test_exact_feature_expectations_match_monte_carlo_on_slippery_ice() -> None:
    game = with_gamma(frozen_lake("4x4", is_slippery=True), 0.9)
    features = arrival_features(game)
    policy = soft_value_iteration(game, 0.5).policy
    demos = sample_trajectories(game, policy, 20_000, np.random.default_rng(0), max_steps=400)
    exact = feature_expectations(game, features, policy, np.asarray(game.initial))
    sampled = expert_feature_counts(game, features, demos)
    np.testing.assert_allclose(sampled, exact, atol=0.02)
    assert exact.sum() > 1.0


def test_the_fit_closes_the_feature_gap_and_recovers_the_experts_policy_on_frozen_lake_8x8() -> None:
    game = with_gamma(frozen_lake("8x8", is_slippery=False), 0.95)
    demos = sample_trajectories(game, expert_policy(game), 50, np.random.default_rng(0), starts=live_starts(game))
    result = maxent_irl(game, demos)
    assert result.gaps[-1] < 0.05 * result.gaps[0]
    assert optimal_action_agreement(game, result.rewards) >= 0.95  # measured: 1.0
    # Without the fit (all rewards 0) the greedy action is the first everywhere: far from the expert.
    assert optimal_action_agreement(game, np.zeros_like(result.rewards)) < 0.5
    assert np.all(result.rewards[np.asarray(game.terminal)] == 0.0)


def test_the_recovered_reward_explains_cliff_walking_and_slippery_ice() -> None:
    cliff = with_gamma(cliff_walking(), 0.95)
    demos = sample_trajectories(cliff, expert_policy(cliff), 20, np.random.default_rng(1), starts=live_starts(cliff))
    assert optimal_action_agreement(cliff, maxent_irl(cliff, demos, config=MaxEntIRLConfig(iterations=400)).rewards) == 1.0
    ice = with_gamma(frozen_lake("4x4", is_slippery=True), 0.95)
    demos = sample_trajectories(ice, expert_policy(ice), 200, np.random.default_rng(0), starts=live_starts(ice))
    assert optimal_action_agreement(ice, maxent_irl(ice, demos).rewards) >= 0.95  # measured: 1.0


def test_errors_name_what_is_wrong() -> None:
    game = chain()
    with pytest.raises(ConfigError, match="no demonstrations"):
        maxent_irl(game, [])
    with pytest.raises(ConfigError, match=r"features need shape \[S, A, K\]"):
        maxent_irl(game, [(np.array([0]), np.array([0]))], features=np.zeros((3, 3, 2)))
    with pytest.raises(ConfigError, match="maxent_irl.temperature"):
        MaxEntIRLConfig(temperature=0.0)
    undiscounted = with_gamma(game, 1.0)
    stay = np.array([[0.0, 1.0], [0.0, 1.0], [1.0, 0.0]])  # never leaves s0
    with pytest.raises(SolverError, match="infinite"):
        occupancy(undiscounted, stay, [1.0, 0.0, 0.0])
    with pytest.raises(MarkovGameError, match="rewards"):
        with_rewards(game, np.zeros((3, 3)))
