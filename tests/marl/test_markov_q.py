"""Minimax-Q, Nash-Q and friend-or-foe Q (`marl.ctde.markov_q`): stage games, values derived by hand, soccer, grid game."""

from __future__ import annotations

import numpy as np
import pytest

import games
from games.markov import MarkovGame
from games.markov_solvers import evaluate_profile, markov_nash_conv, shapley_value_iteration
from marl.collector import VectorCollector
from marl.core import GameHandle, JointLearner
from marl.ctde.markov_q import (
    FriendOrFoeQ, FriendOrFoeQConfig, MinimaxQ, MinimaxQConfig, NashQ, NashQConfig, maximin, stage_nash,
    support_enumeration,
)
from marl.ctde.registry import build_trainer
from marl.envs import game_handle
from marl.errors import CheckpointError, ConfigError
from marl.train import collect_and_update

# --- games -----------------------------------------------------------------------------------------

BIASED = np.array([[3.0, -1.0], [-2.0, 1.0]])  # no saddle point: value 1/7, row (3/7, 4/7), column (2/7, 5/7)
PENNIES = np.array([[1.0, -1.0], [-1.0, 1.0]])


def chain_game(stages: list[np.ndarray], gamma: float, second: list[np.ndarray] | None = None) -> MarkovGame:
    """States 0..k-1 played in order, stage k's payoffs `stages[k]` (player 1: `second[k]`, default −stages[k]); then terminal."""
    k = len(stages)
    n = stages[0].shape[0]
    P = np.zeros((k + 1, n, n, k + 1))
    R = np.zeros((2, k + 1, n, n))
    for s in range(k):
        P[s, :, :, s + 1] = 1.0
        R[0, s] = stages[s]
        R[1, s] = -stages[s] if second is None else second[s]
    P[k, :, :, k] = 1.0
    terminal = np.zeros(k + 1, dtype=bool)
    terminal[k] = True
    return MarkovGame(P, R, gamma=gamma, initial=np.eye(k + 1)[0], terminal=terminal, players=["row", "col"])


def handle(game: MarkovGame, kind: str = "zero-sum") -> GameHandle:
    env = game.parallel_env(max_steps=50)
    agents = tuple(env.possible_agents)
    return GameHandle("test/chain", {}, lambda: game.parallel_env(max_steps=50), agents,
                      {a: env.observation_space(a) for a in agents}, {a: env.action_space(a) for a in agents}, kind)


def train(learner: JointLearner, game_handle_: GameHandle, steps: int, seed: int = 0, chunk: int = 10) -> None:
    collector = VectorCollector(game_handle_.make_env, 1, seed)
    done = 0
    while done < steps:
        taken, _ = collect_and_update(collector, learner, chunk, 0)
        done += taken
    collector.close()


def one_hot(size: int, state: int) -> np.ndarray:
    return np.eye(size, dtype=np.float32)[[state]]


def tabulate(policy, num_states: int) -> np.ndarray:
    return policy.action_probabilities(np.eye(num_states, dtype=np.float32))


# --- stage games ------------------------------------------------------------------------------------


def test_maximin_reads_saddle_points_and_solves_the_rest_by_lp() -> None:
    value, x = maximin(BIASED)
    assert value == pytest.approx(1 / 7, abs=1e-9)
    np.testing.assert_allclose(x, [3 / 7, 4 / 7], atol=1e-9)
    # A saddle point at (row 1, column 0): value 2, the row that guarantees it played for sure.
    value, x = maximin(np.array([[1.0, 5.0], [2.0, 3.0]]))
    assert value == 2.0 and x.tolist() == [0.0, 1.0]
    # A constant game: every row guarantees the value, so all are played.
    value, x = maximin(np.zeros((3, 2)))
    assert value == 0.0 and x.tolist() == pytest.approx([1 / 3] * 3)


def test_stage_nash_prefers_the_best_pure_equilibrium_and_enumerates_supports_otherwise() -> None:
    # Battle of the sexes: pure equilibria (0, 0) paying (3, 2) and (1, 1) paying (2, 3); both sum to 5:
    # the first in lexicographic order is chosen. A coordination game picks the payoff-dominant one.
    values, x, y = stage_nash(np.array([[3.0, 0.0], [0.0, 2.0]]), np.array([[2.0, 0.0], [0.0, 3.0]]))
    assert values.tolist() == [3.0, 2.0] and x.tolist() == [1.0, 0.0] and y.tolist() == [1.0, 0.0]
    values, x, y = stage_nash(np.array([[1.0, 0.0], [0.0, 4.0]]), np.array([[1.0, 0.0], [0.0, 4.0]]))
    assert values.tolist() == [4.0, 4.0] and x.tolist() == [0.0, 1.0]
    # Matching pennies has no pure equilibrium: support enumeration gives the mixed one.
    values, x, y = stage_nash(BIASED, -BIASED)
    np.testing.assert_allclose([x, y], [[3 / 7, 4 / 7], [2 / 7, 5 / 7]], atol=1e-12)
    np.testing.assert_allclose(values, [1 / 7, -1 / 7], atol=1e-12)
    # Every equilibrium of a nondegenerate 3x3 game: rock-paper-scissors has exactly the uniform one.
    rps = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])
    found = support_enumeration(rps, -rps)
    assert len(found) == 1
    np.testing.assert_allclose(found[0], [[1 / 3] * 3, [1 / 3] * 3], atol=1e-12)


# --- minimax-Q --------------------------------------------------------------------------------------


@pytest.mark.parametrize("matrix, value, row, column", [
    (PENNIES, 0.0, [0.5, 0.5], [0.5, 0.5]),
    (BIASED, 1 / 7, [3 / 7, 4 / 7], [2 / 7, 5 / 7]),
])
def test_minimax_q_learns_the_value_and_maximin_strategies_of_a_matrix_game(matrix, value, row, column) -> None:
    game = chain_game([matrix], gamma=0.9)
    learner = MinimaxQ(MinimaxQConfig(step_size="visits", epsilon=1.0), handle(game), 0)
    train(learner, handle(game), 200)
    np.testing.assert_allclose(learner.state_values(one_hot(2, 0))[0], [value, -value], atol=1e-9)
    greedy = learner.policies(explore=False)
    np.testing.assert_allclose(tabulate(greedy["row"], 2)[0], row, atol=1e-9)
    np.testing.assert_allclose(tabulate(greedy["col"], 2)[0], column, atol=1e-9)
    # Exploring: ε = 1 is uniform.
    np.testing.assert_allclose(tabulate(learner.policies(explore=True)["row"], 2)[0], [0.5, 0.5])


def test_minimax_q_backs_up_the_next_states_value() -> None:
    # Stage 0 pays nothing and leads to the biased game: V(s0) = γ · 1/7 with γ = 0.5.
    game = chain_game([np.zeros((2, 2)), BIASED], gamma=0.5)
    learner = MinimaxQ(MinimaxQConfig(gamma=0.5, alpha=0.5, alpha_decay=1.0, epsilon=1.0), handle(game), 0)
    train(learner, handle(game), 2000)
    np.testing.assert_allclose(learner.state_values(np.eye(3, dtype=np.float32))[:2, 0], [0.5 / 7, 1 / 7], atol=1e-9)
    np.testing.assert_allclose(learner.q_tables(one_hot(3, 0))[0, 0], np.full((2, 2), 0.5 / 7), atol=1e-9)


def test_minimax_q_on_a_stochastic_game_with_a_cycle_approaches_the_shapley_values() -> None:
    # s0: matching pennies, then s1 with probability 1/2 (1 after (0, 0)), else s0 again;
    # s1: the biased game, then s0 with probability 0.3, else the end. γ 0.9.
    P = np.zeros((3, 2, 2, 3))
    P[0, :, :, :2] = 0.5
    P[0, 0, 0] = [0.0, 1.0, 0.0]
    P[1, :, :, 0], P[1, :, :, 2], P[2, :, :, 2] = 0.3, 0.7, 1.0
    R = np.zeros((2, 3, 2, 2))
    R[0, 0], R[0, 1] = PENNIES, BIASED
    R[1] = -R[0]
    game = MarkovGame(P, R, gamma=0.9, initial=[1, 0, 0], terminal=[False, False, True], players=["row", "col"])
    exact = shapley_value_iteration(game).values  # (0.1574, 0.1853, 0)
    learner = MinimaxQ(MinimaxQConfig(epsilon=1.0, alpha=1.0, alpha_decay=0.01 ** (1 / 3000)), handle(game), 0)
    train(learner, handle(game), 3000, chunk=100)
    learned = learner.state_values(np.eye(3, dtype=np.float32))
    np.testing.assert_allclose(learned[:2, 0], exact[:2], atol=0.01)
    np.testing.assert_allclose(learned[:2, 1], -exact[:2], atol=0.01)
    assert abs(learned[0, 0]) > 0.1  # not the untrained 0


# --- Nash-Q ------------------------------------------------------------------------------------------


def grid_goal_at_step_four(game: MarkovGame, profile: list[np.ndarray]) -> float:
    """Probability that both players of grid game 1 reach their goals together at step 4 (the shortest)."""
    distribution = np.asarray(game.initial, dtype=np.float64)
    for _ in range(4):
        joint = np.einsum("s,sa,sb->sab", distribution, profile[0], profile[1])
        distribution = np.einsum("sab,sabt->t", joint, game.transitions)
    return float(distribution[game.state_names.index("goal both")])


def test_nash_q_on_grid_game_ends_on_a_nash_equilibrium_path() -> None:
    grid = games.model("markov/grid_game")
    grid_handle = game_handle("markov/grid_game")
    learner = build_trainer("nash_q", {}, grid_handle, 0)
    train(learner, grid_handle, 10_000, seed=0, chunk=100)
    greedy = learner.policies(explore=False)
    profile = [tabulate(greedy[a], grid.num_states) for a in grid.players]
    assert grid_goal_at_step_four(grid, profile) == pytest.approx(1.0)
    # Both get 100 γ^3, the most either can get, so no deviation gains: an equilibrium of the Markov game.
    np.testing.assert_allclose(evaluate_profile(grid, profile) @ grid.initial, [100 * 0.99**3] * 2, atol=1e-9)
    assert markov_nash_conv(grid, profile).nash_conv == pytest.approx(0.0, abs=1e-6)
    # The learned start values are averages (α = 1/visits) of targets that began at 0: below the
    # equilibrium payoff, not yet at it.
    start = int(np.argmax(grid.initial))
    learned = learner.state_values(one_hot(grid.num_states, start))[0]
    assert np.all(learned > 50.0) and np.all(learned <= 100 * 0.99**3 + 1e-9), learned


def test_nash_q_solves_a_general_sum_chain_with_a_mixed_stage() -> None:
    # Stage 0 is a coordination game on top of the continuation; stage 1 is matching pennies for (1, -1) payoffs.
    coordination = np.array([[2.0, 0.0], [0.0, 1.0]])
    game = chain_game([coordination, PENNIES], gamma=1.0, second=[coordination, -PENNIES])
    learner = NashQ(NashQConfig(gamma=1.0), handle(game, "general-sum"), 0)
    train(learner, handle(game, "general-sum"), 4000)
    np.testing.assert_allclose(learner.state_values(np.eye(3, dtype=np.float32))[:2], [[2.0, 2.0], [0.0, 0.0]], atol=0.02)
    greedy = learner.policies(explore=False)
    np.testing.assert_allclose(tabulate(greedy["row"], 3)[:2], [[1.0, 0.0], [0.5, 0.5]], atol=0.02)


# --- friend-or-foe Q ---------------------------------------------------------------------------------


def test_foe_q_is_minimax_q_and_friend_q_maximises_over_joint_actions() -> None:
    game = chain_game([BIASED], gamma=0.9)
    foe = FriendOrFoeQ(FriendOrFoeQConfig(step_size="visits", epsilon=1.0), handle(game), 0)
    train(foe, handle(game), 200)
    np.testing.assert_allclose(foe.state_values(one_hot(2, 0))[0], [1 / 7, -1 / 7], atol=1e-9)
    # Friends in a common-payoff game: both go for the best joint action (1, 1) paying 4.
    common = np.array([[1.0, 0.0], [0.0, 4.0]])
    team = chain_game([common], gamma=0.9, second=[common])
    friend = FriendOrFoeQ(FriendOrFoeQConfig(relation="friend", step_size="visits", epsilon=1.0), handle(team, "cooperative"), 0)
    train(friend, handle(team, "cooperative"), 200)
    np.testing.assert_allclose(friend.state_values(one_hot(2, 0))[0], [4.0, 4.0])
    greedy = friend.policies(explore=False)
    assert tabulate(greedy["row"], 2)[0].tolist() == [0.0, 1.0] and tabulate(greedy["col"], 2)[0].tolist() == [0.0, 1.0]
    # Foe-Q in the same game is cautious: the maximin of [[1, 0], [0, 4]] is 0.8 with (0.8, 0.2).
    cautious = FriendOrFoeQ(FriendOrFoeQConfig(step_size="visits", epsilon=1.0), handle(team, "cooperative"), 0)
    train(cautious, handle(team, "cooperative"), 200)
    np.testing.assert_allclose(cautious.state_values(one_hot(2, 0))[0], [0.8, 0.8], atol=1e-9)


# --- plumbing ----------------------------------------------------------------------------------------


def test_state_dict_resumes_exactly_and_refuses_another_algorithm() -> None:
    soccer_handle = game_handle("markov/soccer")
    straight = build_trainer("minimax_q", {}, soccer_handle, 0)
    collector = VectorCollector(soccer_handle.make_env, 2, 5)
    for _ in range(20):
        collect_and_update(collector, straight, 10, 0)
    saved = straight.state_dict()
    restored = build_trainer("minimax_q", {}, soccer_handle, 0)
    restored.load_state_dict(saved)
    batches = [collector.collect(straight.policies(explore=True), 10) for _ in range(10)]
    for learner in (straight, restored):
        for batch in batches:
            learner.observe(batch)
            learner.update()
    probe = np.eye(soccer_handle.observation_spaces["A"].shape[0], dtype=np.float32)
    np.testing.assert_array_equal(straight.q_tables(probe), restored.q_tables(probe))
    np.testing.assert_array_equal(straight.state_values(probe), restored.state_values(probe))
    assert straight.alpha == restored.alpha and straight.num_updates == restored.num_updates > 0
    nash = build_trainer("nash_q", {}, soccer_handle, 0)
    with pytest.raises(CheckpointError, match="minimax_q"):
        nash.load_state_dict(saved)


def test_bad_games_and_configs_are_refused() -> None:
    with pytest.raises(ConfigError, match="two-player"):
        build_trainer("minimax_q", {}, game_handle("mpe/simple_spread?N=3"), 0)
    with pytest.raises(ConfigError, match="relation"):
        build_trainer("fof_q", {"relation": "ally"}, game_handle("markov/soccer"), 0)
    with pytest.raises(ConfigError, match="alpha_decay"):
        MinimaxQConfig(alpha_decay=0.0)
