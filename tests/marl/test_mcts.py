"""marl.planning.mcts: UCT finds forced wins and blocks, PUCT with exact values plays minimax, noise, counts, seeds."""

from __future__ import annotations

import numpy as np
import pyspiel
import pytest

from marl.errors import ConfigError
from marl.planning.mcts import MCTS, MCTSConfig, RandomRolloutEvaluator


def position(game: str, moves: list[int]) -> pyspiel.State:
    state = pyspiel.load_game(game).new_initial_state()
    for move in moves:
        state.apply_action(move)
    return state


def uct(game: str, simulations: int, batch_size: int = 1, seed: int = 0) -> MCTS:
    return MCTS(pyspiel.load_game(game), RandomRolloutEvaluator(1, seed),
                MCTSConfig(num_simulations=simulations, batch_size=batch_size))


class Solver:
    """Exact returns of both players under optimal play (memoised over the state string), as an MCTS evaluator."""

    def __init__(self) -> None:
        self.memo: dict[str, float] = {}
        self.calls = 0

    def value(self, state: pyspiel.State) -> float:
        key = str(state)
        if key not in self.memo:
            if state.is_terminal():
                self.memo[key] = state.returns()[0]
            else:
                values = [self.value(state.child(a)) for a in state.legal_actions()]
                self.memo[key] = max(values) if state.current_player() == 0 else min(values)
        return self.memo[key]

    def optimal(self, state: pyspiel.State) -> set[int]:
        sign = 1.0 if state.current_player() == 0 else -1.0
        values = {a: sign * self.value(state.child(a)) for a in state.legal_actions()}
        return {a for a, v in values.items() if v == max(values.values())}

    def evaluate(self, states):
        self.calls += 1
        v = np.asarray([self.value(s) for s in states])
        return None, np.stack([v, -v], axis=1)


# x x .      x to move: 2 wins.
TTT_WIN = [0, 3, 1, 4]
# x . o / . o . / . . x   x to move: 6 must be blocked (o threatens 2-4-6), x has no win.
TTT_BLOCK = [0, 4, 8, 2]
# x in columns 1, 2, 3 on the bottom row (o on top of each): columns 0 and 4 win for x.
C4_WIN = [1, 1, 2, 2, 3, 3]
# o has three in column 3; x (to move) must play 3.
C4_BLOCK = [0, 3, 6, 3, 0, 3]


@pytest.mark.parametrize("batch_size", [1, 4])
def test_uct_takes_the_winning_move_in_tic_tac_toe(batch_size):
    result = uct("tic_tac_toe", 300, batch_size).search(position("tic_tac_toe", TTT_WIN), np.random.default_rng(0))
    assert result.best_action() == 2


@pytest.mark.parametrize("batch_size", [1, 4])
def test_uct_blocks_in_tic_tac_toe(batch_size):
    result = uct("tic_tac_toe", 400, batch_size).search(position("tic_tac_toe", TTT_BLOCK), np.random.default_rng(1))
    assert result.best_action() == 6


def test_uct_takes_a_winning_move_in_connect_four():
    result = uct("connect_four", 400).search(position("connect_four", C4_WIN), np.random.default_rng(0))
    assert result.best_action() in (0, 4)
    # The winning edges are valued as wins (+1 for x); the others not.
    q = dict(zip(result.actions.tolist(), result.q.tolist()))
    assert max(q[0], q[4]) == pytest.approx(1.0)


def test_uct_blocks_in_connect_four():
    result = uct("connect_four", 800, batch_size=8).search(position("connect_four", C4_BLOCK), np.random.default_rng(0))
    assert result.best_action() == 3


def test_puct_with_uniform_prior_and_exact_values_plays_minimax():
    game = pyspiel.load_game("tic_tac_toe")
    solver = Solver()
    search = MCTS(game, solver, MCTSConfig(num_simulations=300, rule="puct", exploration=1.0, batch_size=1))
    rng = np.random.default_rng(3)
    checked = suboptimal_exists = 0
    for _ in range(25):
        state = game.new_initial_state()
        for _ in range(int(rng.integers(0, 6))):
            state.apply_action(int(rng.choice(state.legal_actions())))
            if state.is_terminal():
                break
        if state.is_terminal():
            continue
        optimal = solver.optimal(state)
        suboptimal_exists += len(optimal) < len(state.legal_actions())
        assert search.search(state, rng).best_action() in optimal, str(state)
        checked += 1
    assert checked >= 15 and suboptimal_exists >= 10  # positions where a wrong move was possible


def test_dirichlet_noise_only_at_the_root():
    game = pyspiel.load_game("tic_tac_toe")
    config = MCTSConfig(num_simulations=200, rule="puct", dirichlet_alpha=0.3, dirichlet_epsilon=1.0)
    search = MCTS(game, RandomRolloutEvaluator(1, 0), config)
    state = game.new_initial_state()
    noisy = search.search(state, np.random.default_rng(0), add_noise=True)
    assert not np.allclose(noisy.priors, 1.0 / 9)  # ε = 1: the root prior is the noise
    assert noisy.priors.sum() == pytest.approx(1.0)
    assert search.num_nodes > 20
    for node in range(1, search.num_nodes):
        count = int(search.node_count[node])
        if count:
            first = int(search.node_first[node])
            np.testing.assert_allclose(search.edge_prior[first : first + count], 1.0 / count)
    clean = search.search(state, np.random.default_rng(0), add_noise=False)
    np.testing.assert_allclose(clean.priors, 1.0 / 9)


class ZeroValue:
    """Uniform priors and value 0 for every player."""

    def evaluate(self, states):
        return None, np.zeros((len(states), 2))


@pytest.mark.parametrize("rule", ["uct", "puct"])
@pytest.mark.parametrize("batch_size", [1, 3, 8])
def test_visit_counts_sum_to_simulations(rule, batch_size):
    game = pyspiel.load_game("tic_tac_toe")
    search = MCTS(game, RandomRolloutEvaluator(1, 0), MCTSConfig(num_simulations=37, rule=rule, batch_size=batch_size))
    for moves in ([], [0, 4, 8, 2, 6, 3]):  # the opening, and a position with terminal leaves two plies down
        result = search.search(position("tic_tac_toe", moves), np.random.default_rng(0))
        assert result.visits.sum() == 37


@pytest.mark.parametrize("rule", ["uct", "puct"])
@pytest.mark.parametrize("batch_size", [1, 3, 8])
def test_no_virtual_loss_is_left_after_a_search(rule, batch_size):
    # Every leaf is worth 0 and no terminal state is reached, so W must end at exactly 0 on every edge, and the
    # visits of an edge minus those of the edges below it count the simulations that ended at its child.
    game = pyspiel.load_game("tic_tac_toe")
    search = MCTS(game, ZeroValue(), MCTSConfig(num_simulations=37, rule=rule, batch_size=batch_size))
    search.search(game.new_initial_state(), np.random.default_rng(0))
    edges = search.num_edges
    assert not (search.node_player[: search.num_nodes] == int(pyspiel.PlayerId.TERMINAL)).any()
    np.testing.assert_array_equal(search.edge_w[:edges], 0.0)
    ended = []
    for edge in np.flatnonzero(search.edge_child[:edges] >= 0):
        child = int(search.edge_child[edge])
        first, count = int(search.node_first[child]), int(search.node_count[child])
        ended.append(search.edge_n[edge] - search.edge_n[first : first + count].sum())
    assert min(ended) >= 1 and sum(ended) == 37


def test_virtual_loss_spreads_a_batch_over_different_leaves():
    # PUCT, prior 0.6 on move 7 and 0.05 on each other move, values 0, c = 1.5. The first batch of 4 after the
    # root: the first path takes 7; with virtual loss 1 its Q becomes -1 (score -1 + 1.5·0.6·√2/2 = -0.36 < the
    # others' 1.5·0.05·√2 = 0.11), so the next paths take the first untried moves 0, 1, 2. Without virtual loss
    # move 7 still scores highest (0.64), and every path of the batch ends at the same pending leaf.
    game = pyspiel.load_game("tic_tac_toe")
    for loss, leaves in ((1.0, [7, 0, 1, 2]), (0.0, [7])):
        evaluator = FixedPrior(7, 0.6, 9)
        config = MCTSConfig(num_simulations=4, rule="puct", exploration=1.5, batch_size=4, virtual_loss=loss)
        result = MCTS(game, evaluator, config).search(game.new_initial_state(), np.random.default_rng(0))
        assert evaluator.batches == [[-1], leaves]  # the root, then one call for the batch's distinct leaves
        visits = dict(zip(result.actions.tolist(), result.visits.tolist()))
        assert visits[7] == (1 if loss else 4) and sum(visits.values()) == 4


def test_chance_nodes_are_sampled():
    game = pyspiel.load_game("pig", {"winscore": 10})
    state = game.new_initial_state()
    assert not state.is_chance_node()
    search = MCTS(game, RandomRolloutEvaluator(1, 0), MCTSConfig(num_simulations=60))
    result = search.search(state, np.random.default_rng(0))
    assert result.visits.sum() == 60
    assert (search.node_player[: search.num_nodes] == int(pyspiel.PlayerId.CHANCE)).any()


def test_same_seed_same_search():
    a = uct("connect_four", 200, batch_size=4, seed=5).search(position("connect_four", [3, 3]), np.random.default_rng(9))
    b = uct("connect_four", 200, batch_size=4, seed=5).search(position("connect_four", [3, 3]), np.random.default_rng(9))
    c = uct("connect_four", 200, batch_size=4, seed=6).search(position("connect_four", [3, 3]), np.random.default_rng(9))
    np.testing.assert_array_equal(a.visits, b.visits)
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.visits, c.visits)


def test_temperature():
    result = uct("tic_tac_toe", 100).search(position("tic_tac_toe", TTT_WIN), np.random.default_rng(0))
    greedy = result.policy(0.0)
    assert greedy[2] == 1.0 and greedy.sum() == 1.0
    soft = result.policy(1.0)
    np.testing.assert_allclose(soft[result.actions], result.visits / result.visits.sum())
    assert soft.sum() == pytest.approx(1.0)
    hot = result.policy(100.0)
    assert hot[result.actions].min() > 0.15  # large T: close to uniform over the 5 legal moves


def test_rejects_bad_settings_and_games():
    with pytest.raises(ConfigError, match=r"mcts\.num_simulations: expected a value >= 1"):
        MCTSConfig(num_simulations=0)
    with pytest.raises(ConfigError, match=r"mcts\.rule: unknown value 'ucb'"):
        MCTSConfig(rule="ucb")
    with pytest.raises(ConfigError, match=r"mcts\.dirichlet_epsilon: expected a value <= 1"):
        MCTSConfig(dirichlet_epsilon=1.5)
    with pytest.raises(ConfigError, match="perfect information"):
        MCTS(pyspiel.load_game("kuhn_poker"), RandomRolloutEvaluator())
    with pytest.raises(ConfigError, match="turn-based"):
        MCTS(pyspiel.load_game("matrix_rps"), RandomRolloutEvaluator())
    with pytest.raises(ConfigError, match="terminal"):
        uct("tic_tac_toe", 10).search(position("tic_tac_toe", [0, 3, 1, 4, 2]), np.random.default_rng(0))


class FixedPrior:
    """Value 0 everywhere and a prior that puts `weight` on one action (the rest spread evenly); records its calls."""

    def __init__(self, action: int, weight: float, num_actions: int) -> None:
        self.row = np.full(num_actions, (1.0 - weight) / (num_actions - 1))
        self.row[action] = weight
        self.batches: list[list[int]] = []  # per call, the last move of each state (-1 for the initial state)

    def evaluate(self, states):
        self.batches.append([s.history()[-1] if s.history() else -1 for s in states])
        return np.tile(self.row, (len(states), 1)), np.zeros((len(states), 2))


def test_puct_follows_the_prior_when_values_are_equal():
    game = pyspiel.load_game("tic_tac_toe")
    search = MCTS(game, FixedPrior(7, 0.6, 9), MCTSConfig(num_simulations=50, rule="puct", exploration=1.5))
    result = search.search(game.new_initial_state(), np.random.default_rng(0))
    visits = dict(zip(result.actions.tolist(), result.visits.tolist()))
    assert max(visits, key=visits.get) == 7 and visits[7] > 0.5 * 50
    np.testing.assert_allclose(result.priors, FixedPrior(7, 0.6, 9).row)  # all 9 moves legal: the prior as given
    # Priors are renormalised over the legal moves: with 7 taken, the rest share it evenly.
    state = game.new_initial_state().child(7)
    again = search.search(state, np.random.default_rng(0))
    np.testing.assert_allclose(again.priors, 1.0 / 8)
