"""Shapley value iteration, best responses and NashConv on tabular Markov games (seed A13.259)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from games import markov_solvers as ms
from games.errors import PolicyError, SolverError
from games.markov import MarkovGame, markov_game
from games.nash import zero_sum_lp


def one_state_game(matrix: np.ndarray, gamma: float, stay: float = 0.0) -> MarkovGame:
    """State 0 plays `matrix` (row player's payoff) and stays with probability `stay`, else ends."""
    rows, cols = matrix.shape
    transitions = np.zeros((2, rows, cols, 2))
    transitions[0, :, :, 0] = stay
    transitions[0, :, :, 1] = 1.0 - stay
    transitions[1, :, :, 1] = 1.0
    rewards = np.zeros((2, 2, rows, cols))
    rewards[0, 0], rewards[1, 0] = matrix, -matrix
    return MarkovGame(transitions, rewards, gamma=gamma, initial=[1.0, 0.0], terminal=[False, True], name="one_state")


@pytest.fixture(scope="module")
def soccer() -> MarkovGame:
    """Littman's soccer (zero-sum, γ 0.9)."""
    return markov_game("soccer")


@pytest.fixture(scope="module")
def soccer_solution(soccer) -> ms.MarkovSolution:
    """Shapley value iteration on soccer, shared by the soccer tests (about a second)."""
    return ms.shapley_value_iteration(soccer, epsilon=1e-8)


def test_one_state_game_is_the_matrix_game():
    matrix = np.random.default_rng(7).normal(size=(4, 3))
    value, _, _ = zero_sum_lp(matrix)
    solution = ms.shapley_value_iteration(one_state_game(matrix, gamma=0.9), epsilon=1e-10)
    assert solution.converged
    assert solution.values[0] == pytest.approx(value, abs=1e-10)
    assert solution.values[1] == 0.0
    x, y = solution.policies[0][0], solution.policies[1][0]
    # The maximin strategies guarantee the value against every reply.
    assert (x @ matrix).min() >= value - 1e-10
    assert (matrix @ y).max() <= value + 1e-10

    rps = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])
    solution = ms.shapley_value_iteration(one_state_game(rps, gamma=0.5), epsilon=1e-12)
    assert solution.values[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(solution.policies[0][0], [1 / 3] * 3, atol=1e-9)


def test_discounted_repetition_has_the_closed_form_value():
    # val(M + c) = val(M) + c, so staying with probability q gives V = val(M) / (1 - γ q).
    matrix = np.array([[3.0, -1.0], [-2.0, 1.0]])  # mixed: x = (3/7, 4/7), value 1/7
    gamma, stay = 0.95, 0.9
    value, _, _ = zero_sum_lp(matrix)
    solution = ms.shapley_value_iteration(one_state_game(matrix, gamma, stay), epsilon=1e-9)
    expected = value / (1.0 - gamma * stay)
    assert value == pytest.approx(1 / 7, abs=1e-9)
    assert solution.converged and solution.error_bound < 1e-9
    assert abs(solution.values[0] - expected) <= 1e-9
    assert solution.iterations > 50  # γq = 0.855: the bound needs many sweeps, not one


def test_gamma_one_finite_horizon_and_an_endless_loop():
    matrix = np.array([[2.0, 0.0], [0.0, 1.0]])
    solution = ms.shapley_value_iteration(one_state_game(matrix, gamma=1.0), epsilon=1e-9)
    assert solution.converged and solution.error_bound < 1e-12
    assert solution.values[0] == pytest.approx(2 / 3, abs=1e-12)
    endless = one_state_game(np.ones((1, 1)), gamma=1.0, stay=1.0)
    with pytest.raises(SolverError, match="forever"):
        ms.evaluate_profile(endless, ms.uniform_profile(endless))


def test_soccer_values_and_symmetry(soccer, soccer_solution):
    solution = soccer_solution
    assert solution.converged and solution.error_bound < 1e-8
    values = solution.values
    assert values.min() >= -1.0 - 1e-12 and values.max() <= 1.0 + 1e-12
    assert np.all(values[soccer.terminal] == 0.0)
    # The support reuse means only a fraction of the states x sweeps needed an LP.
    assert solution.lp_calls < 0.5 * solution.iterations * (~soccer.terminal).sum()

    # Swapping the players' roles is the point reflection of the field ((r, c) -> (3 - r, 4 - c)),
    # which also swaps the goals: V(s) = -V(swap(s)). Flipping the rows alone keeps V.
    index = {name: i for i, name in enumerate(soccer.state_names)}
    pattern = re.compile(r"A\((\d),(\d)\) B\((\d),(\d)\) ball:([AB])")
    checked = 0
    for name, s in index.items():
        match = pattern.fullmatch(name)
        if match is None:
            continue
        ra, ca, rb, cb = (int(v) for v in match.groups()[:4])
        ball = match.group(5)
        swapped = f"A({3 - rb},{4 - cb}) B({3 - ra},{4 - ca}) ball:{'B' if ball == 'A' else 'A'}"
        flipped = f"A({3 - ra},{ca}) B({3 - rb},{cb}) ball:{ball}"
        assert values[s] == pytest.approx(-values[index[swapped]], abs=3e-8)
        assert values[s] == pytest.approx(values[index[flipped]], abs=3e-8)
        checked += 1
    assert checked == 760
    # The start (A at (1,3), B at (2,1), possession a coin flip) is itself symmetric: value 0.
    assert solution.value(soccer.initial) == pytest.approx(0.0, abs=1e-8)
    assert values[index["A(1,3) B(2,1) ball:A"]] > 0.1


def test_soccer_values_are_a_fixed_point_of_the_lp_operator(soccer, soccer_solution):
    # Independent of the solver's support reuse: every state's matrix game, solved by the LP.
    values = soccer_solution.values
    q = soccer.rewards[0] + soccer.gamma * (soccer.transitions @ values)
    live = np.flatnonzero(~soccer.terminal)
    residual = max(abs(zero_sum_lp(q[s])[0] - values[s]) for s in live[::3])
    assert residual < 1e-7


def test_soccer_maximin_profile_is_an_equilibrium(soccer, soccer_solution):
    result = ms.markov_nash_conv(soccer, soccer_solution.policies)
    assert -1e-9 <= result.nash_conv < 1e-6
    assert result.values[0] == pytest.approx(0.0, abs=1e-8)
    assert result.values[0] + result.values[1] == pytest.approx(0.0, abs=1e-12)
    uniform = ms.markov_nash_conv(soccer, ms.uniform_profile(soccer))
    assert uniform.nash_conv > 0.5
    # Against the uniform defender, the best response of A is worth more than the game value.
    assert uniform.best_response_values[0] > 0.3


def test_soccer_evaluation_solves_the_bellman_equation(soccer, soccer_solution):
    profile = [soccer_solution.policies[0], ms.uniform_profile(soccer)[1]]
    values = ms.evaluate_profile(soccer, profile)
    # Iterative policy evaluation (A13.114) from zero must reach the same fixed point.
    joint = np.einsum("sa,sb->sab", *profile)
    r = np.einsum("sab,psab->ps", joint, soccer.rewards)
    p = np.einsum("sab,sabt->st", joint, soccer.transitions)
    iterate = np.zeros_like(values)
    for _ in range(400):
        iterate = np.where(soccer.terminal, 0.0, r + soccer.gamma * iterate @ p.T)
    np.testing.assert_allclose(values, iterate, atol=1e-12)
    # Player A's maximin strategy guarantees the Shapley value against anything.
    assert np.all(values[0] >= soccer_solution.values - 1e-7)


def test_grid_game_best_responses():
    game = markov_game("grid_game")
    with pytest.raises(SolverError, match="general-sum: Shapley value iteration needs a two-player zero-sum game"):
        ms.shapley_value_iteration(game)
    with pytest.raises(SolverError, match="general-sum"):
        ms.solve_markov_cli(game)
    # Both always move up: each parks in its column's top cell and never scores (values 0). The best
    # reply walks the 4 cells to its goal and is paid 100 on the 4th step: 100 γ^3 each.
    up = [np.zeros((game.num_states, 4)) for _ in range(2)]
    for strategy in up:
        strategy[:, 0] = 1.0
    result = ms.markov_nash_conv(game, {"player_0": up[0], "player_1": up[1]})
    assert result.values == pytest.approx([0.0, 0.0], abs=1e-12)
    assert result.best_response_values == pytest.approx([100 * 0.99**3] * 2, abs=1e-9)
    assert result.nash_conv == pytest.approx(200 * 0.99**3, abs=1e-9)
    uniform = ms.markov_nash_conv(game, ms.uniform_profile(game))
    assert uniform.nash_conv > 0 and min(uniform.gains) >= 0


def test_profiles_that_do_not_fit(soccer):
    good = ms.uniform_profile(soccer)
    with pytest.raises(PolicyError, match="shape"):
        ms.evaluate_profile(soccer, [good[0][:, :3], good[1]])
    with pytest.raises(PolicyError, match="2 arrays"):
        ms.evaluate_profile(soccer, [good[0]])
    bad = good[0].copy()
    bad[5] = 0.5
    with pytest.raises(PolicyError, match="sums to 2.5"):
        ms.markov_nash_conv(soccer, [bad, good[1]])
    with pytest.raises(PolicyError, match="no strategy for players"):
        ms.evaluate_profile(soccer, {"A": good[0]})
    with pytest.raises(SolverError, match="epsilon"):
        ms.shapley_value_iteration(soccer, epsilon=0.0)


def test_cli_document_and_table():
    matrix = np.array([[3.0, -1.0], [-2.0, 1.0]])
    document, text = ms.solve_markov_cli(one_state_game(matrix, gamma=0.9, stay=0.5), epsilon=1e-9)
    assert document["method"] == "shapley_value_iteration" and document["converged"]
    assert [s["state"] for s in document["states"]] == ["s0"]  # the terminal state is not listed
    expected = (1 / 7) / (1 - 0.45)
    assert document["value"] == pytest.approx(expected, abs=1e-9)
    assert document["states"][0]["policies"]["player_0"] == pytest.approx({"a0": 3 / 7, "a1": 4 / 7}, abs=1e-9)
    assert "error bound" in text and "s0" in text and "s1" not in text
