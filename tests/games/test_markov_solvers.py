"""Shapley value iteration, best responses and NashConv on tabular Markov games (seed A13.259)."""

from __future__ import annotations

import re
from pathlib import Path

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


# --- state-dependent action sets ---------------------------------------------------------------
#
# examples/markov_state_actions.json, gamma 0.9: "pennies" plays the 2x2 game [[2, -1], [-1, 1]]
# and moves to "duel", which plays the 2x3 game [[3, -1, 1], [-2, 2, 1]]; its columns 0 and 1 end
# the game, column 2 leads to "toll", an absorbing 1x1 state paying the row player 0.1 per step.
#   V(toll)    = 0.1 / (1 - γ) = 1, the geometric sum;
#   duel's column 2 is worth 1 + γ·1 = 1.9 in both rows. With x = (p, 1 - p) the columns give
#   5p - 2, 2 - 3p and 1.9: the maximin p = 1/2 equalises the first two at 1/2, so V(duel) = 1/2,
#   x = (1/2, 1/2) and y = (3/8, 5/8, 0) (rows 4q - 1 = 2 - 4q);
#   pennies: val([[2, -1], [-1, 1]]) = 1/5 at x = y = (2/5, 3/5), so V(pennies) = 1/5 + γ/2 = 0.65.

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "markov_state_actions.json"


@pytest.fixture(scope="module")
def ragged() -> MarkovGame:
    """The example with state-dependent action sets."""
    return MarkovGame.from_json(EXAMPLE)


def test_shapley_values_with_state_dependent_actions(ragged):
    solution = ms.shapley_value_iteration(ragged, epsilon=1e-12)
    np.testing.assert_allclose(solution.values, [0.65, 0.5, 1.0, 0.0], atol=1e-11)
    np.testing.assert_allclose(solution.policies[0][0], [2 / 5, 3 / 5], atol=1e-9)
    np.testing.assert_allclose(solution.policies[1][0], [2 / 5, 3 / 5, 0.0], atol=1e-9)
    np.testing.assert_allclose(solution.policies[0][1], [1 / 2, 1 / 2], atol=1e-9)
    np.testing.assert_allclose(solution.policies[1][1], [3 / 8, 5 / 8, 0.0], atol=1e-9)
    np.testing.assert_array_equal(solution.policies[0][2], [1.0, 0.0])  # toll offers one action each
    np.testing.assert_array_equal(solution.policies[1][2], [1.0, 0.0, 0.0])
    assert solution.value(ragged.initial) == pytest.approx(0.65, abs=1e-11)
    result = ms.markov_nash_conv(ragged, solution.policies)
    assert result.values[0] == pytest.approx(0.65, abs=1e-11) and abs(result.nash_conv) < 1e-9
    document, _ = ms.solve_markov_cli(ragged, epsilon=1e-10)
    assert document["states"][2] == {"state": "toll", "value": pytest.approx(1.0, abs=1e-9),
                                     "policies": {"row": {"r0": 1.0}, "col": {"c0": 1.0}}}


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.95])
def test_absorbing_one_action_state_is_the_geometric_sum(ragged, gamma):
    data = ragged.to_dict()
    data["gamma"] = gamma
    game = MarkovGame.from_dict(data)
    solution = ms.shapley_value_iteration(game, epsilon=1e-10)
    toll = 0.1 / (1 - gamma)
    assert solution.values[2] == pytest.approx(toll, abs=1e-9)
    # Column 2 (worth 1 + γ toll > 1/2) stays unplayed, so duel is 1/2 and pennies 1/5 + γ/2.
    assert solution.values[1] == pytest.approx(0.5, abs=1e-9)
    assert solution.values[0] == pytest.approx(0.2 + gamma / 2, abs=1e-9)


def test_best_responses_never_use_an_illegal_action(ragged):
    uniform = ms.uniform_profile(ragged)
    np.testing.assert_allclose(uniform[1][:3], [[0.5, 0.5, 0], [1 / 3, 1 / 3, 1 / 3], [1, 0, 0]])
    # Row against the uniform column: duel rows (3 - 1 + 1.9)/3 = 1.3 and (-2 + 2 + 1.9)/3;
    # pennies rows (2 - 1)/2 + 0.9·1.3 = 1.67 and 0 + 1.17.
    values, strategy = ms.best_response(ragged, uniform, 0)
    np.testing.assert_allclose(values, [1.67, 1.3, 1.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(strategy[:3], [[1, 0], [1, 0], [1, 0]])
    # Column against the uniform row: duel columns -0.5, -0.5, -(1 + 0.9·1) = -1.9 (the toll is
    # avoided); pennies columns -0.5 - 0.45 and 0 - 0.45.
    values, strategy = ms.best_response(ragged, uniform, 1)
    np.testing.assert_allclose(values, [-0.45, -0.5, -1.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(strategy[:3], [[0, 1, 0], [1, 0, 0], [1, 0, 0]])
    # A padded action with the best padded value (0 > -1 in toll) is still never chosen.
    assert np.all(strategy[~ragged.action_masks[1]] == 0)


def test_profiles_on_illegal_actions_are_refused(ragged):
    bad = ms.uniform_profile(ragged)
    bad[1] = bad[1].copy()
    bad[1][0] = [0.5, 0.25, 0.25]
    with pytest.raises(PolicyError, match="gives action 2 probability 0.25 at state pennies, where it is not legal"):
        ms.evaluate_profile(ragged, bad)


def test_gamma_one_with_a_cycle_raises_instead_of_diverging():
    # State 0 pays 1 per step and can loop forever: with γ = 1 the value is infinite.
    matrix = np.array([[1.0]])
    endless = one_state_game(matrix, gamma=1.0, stay=1.0)
    assert ms.endless_states(endless) == [0]
    with pytest.raises(SolverError, match=r"did not converge within 500 sweeps .*with gamma = 1 the game must "
                       r"reach a terminal state \(some joint actions keep the game among states s0 forever\)") as info:
        ms.shapley_value_iteration(endless, max_iterations=500)
    assert "\n" not in str(info.value)
    with pytest.raises(SolverError, match="did not converge within 100000 sweeps"):
        ms.solve_markov_cli(endless)
    with pytest.raises(SolverError, match="must reach a terminal state"):
        ms.best_response(endless, ms.uniform_profile(endless), 0, max_iterations=500)
    # Overflow is caught at once: a reward of 1e308 passes the float range at the second sweep.
    huge = one_state_game(np.array([[1e308]]), gamma=1.0, stay=1.0)
    with pytest.raises(SolverError, match="diverged .values overflowed. at sweep 2; with gamma = 1"):
        ms.shapley_value_iteration(huge)
    # γ < 1 with too few sweeps: the same error, without the γ = 1 hint.
    slow = one_state_game(np.array([[3.0, -1.0], [-2.0, 1.0]]), gamma=0.99, stay=0.99)
    with pytest.raises(SolverError, match=r"did not converge within 5 sweeps \(error bound [0-9.e+]+ > epsilon 1e-08\)$"):
        ms.shapley_value_iteration(slow, max_iterations=5)
    # A γ = 1 loop that the row player leaves (row 0 stays for 0, row 1 ends for 1) has value 1: no error.
    transitions = np.zeros((2, 2, 1, 2))
    transitions[0, 0, 0, 0] = transitions[0, 1, 0, 1] = transitions[1, :, :, 1] = 1.0
    rewards = np.zeros((2, 2, 2, 1))
    rewards[0, 0, 1, 0], rewards[1, 0, 1, 0] = 1.0, -1.0
    exit_game = MarkovGame(transitions, rewards, gamma=1.0, initial=[1.0, 0.0], terminal=[False, True])
    assert ms.endless_states(exit_game) == [0]
    solution = ms.shapley_value_iteration(exit_game)
    assert solution.values[0] == 1.0
