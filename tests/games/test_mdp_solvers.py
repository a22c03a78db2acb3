"""games.mdp_solvers: dynamic programming (A13.110–A13.116) against hand-derived values and the exact linear solve."""

from __future__ import annotations

import numpy as np
import pytest

from games import mdp
from games.errors import PolicyError, SolverError
from games.markov import markov_game
from games.markov_model import MarkovGame
from games.mdp_solvers import (METHODS, exact_policy_evaluation, modified_policy_iteration, policy_evaluation,
                               policy_iteration, soft_policy_evaluation, soft_policy_iteration, soft_value_iteration,
                               solve_mdp, value_iteration)

# A hand-solved MDP, γ = 0.9, with state-dependent actions:
#   A: "safe" pays 1 and stays in A; "risky" pays 0 and goes to B w.p. 0.8, to the terminal T w.p. 0.2.
#   B: one legal action, "cash": pays 20 and ends.      C: one legal action, "pay": pays −5 and ends.
# V*(B) = 20, V*(C) = −5 (its illegal second action, were it allowed, would look better: 0 > −5).
# Q(A, risky) = 0.9 (0.8 · 20) = 14.4; safe forever is worth 1 / (1 − 0.9) = 10, and
# Q(A, safe) = 1 + 0.9 · 14.4 = 13.96 < 14.4, so π*(A) = risky and V* = (14.4, 20, −5, 0).
# Value iteration from 0: V_1(A) = max(1, 0) = 1, V_2(A) = max(1.9, 14.4) = 14.4, V_3 = V_2: 3 sweeps.
# The uniform policy in A: V(A) = ½(1 + 0.9 V(A)) + ½ · 14.4, so 0.55 V(A) = 7.7 and V(A) = 14.
TINY = {
    "gamma": 0.9,
    "players": ["agent_0"],
    "action_names": [["safe/cash/pay", "risky"]],
    "states": [
        {"name": "A", "rewards": [[1.0, 0.0]], "transitions": [[1, 0, 0, 0], [0, 0.8, 0, 0.2]]},
        {"name": "B", "rewards": [[20.0]], "transitions": [[0, 0, 0, 1]]},
        {"name": "C", "rewards": [[-5.0]], "transitions": [[0, 0, 0, 1]]},
        {"name": "T", "terminal": True},
    ],
}
TINY_OPTIMAL = [14.4, 20.0, -5.0, 0.0]


@pytest.fixture(scope="module")
def tiny() -> MarkovGame:
    return MarkovGame.from_dict(TINY)


def test_tiny_mdp_by_hand(tiny: MarkovGame) -> None:
    vi = value_iteration(tiny, theta=1e-12)
    assert vi.values.tolist() == pytest.approx(TINY_OPTIMAL, abs=1e-12)
    assert vi.sweeps == 3 and vi.residual == 0.0
    assert vi.actions.tolist() == [1, 0, 0, -1]  # risky in A; B and C take their only legal action
    assert np.isnan(vi.q[1, 1]) and np.isnan(vi.q[2, 1]) and vi.q[0].tolist() == pytest.approx([13.96, 14.4])
    # Policy iteration from the uniform policy: V^uniform = (14, 20, −5), greedy -> risky, evaluated -> stable.
    pi = policy_iteration(tiny)
    assert pi.iterations == 2 and pi.values.tolist() == pytest.approx(TINY_OPTIMAL, abs=1e-12)
    uniform = exact_policy_evaluation(tiny, [[0.5, 0.5], [1, 0], [1, 0], [0.5, 0.5]])
    assert uniform.values.tolist() == pytest.approx([14.0, 20.0, -5.0, 0.0], abs=1e-12)
    assert modified_policy_iteration(tiny, k=2, theta=1e-12).values.tolist() == pytest.approx(TINY_OPTIMAL, abs=1e-10)


def test_a_policy_on_an_illegal_action_is_refused(tiny: MarkovGame) -> None:
    with pytest.raises(PolicyError, match="not legal"):
        policy_evaluation(tiny, [[0.5, 0.5], [0.5, 0.5], [1, 0], [1, 0]])


def test_iterative_evaluation_stops_by_the_references_rule() -> None:
    """A two-step chain s0 -> s1 -> T paying 1 each, γ = 1 (A13.113): V_1 = (1, 1), V_2 = (2, 1) = V^π, V_3 = V_2.

    The rule max |V_{k+1} − V_k| < θ first holds at sweep 3.
    """
    chain = MarkovGame([[[0, 1, 0]], [[0, 0, 1]], [[0, 0, 1]]], [[[1.0], [1.0], [0.0]]], gamma=1.0, initial=[1, 0, 0],
                       terminal=[False, False, True])
    result = policy_evaluation(chain, [[1.0], [1.0], [1.0]], theta=1e-9)
    assert result.sweeps == 3 and result.values.tolist() == [2.0, 1.0, 0.0] and result.residual == 0.0
    with pytest.raises(SolverError, match="did not reach theta"):
        policy_evaluation(chain, [[1.0], [1.0], [1.0]], theta=1e-9, max_sweeps=2)


# --- FrozenLake 8x8 and CliffWalking: every method against the exact linear solve --------------------------

# γ = 0.99 for both (the undiscounted versions are checked below). θ = 1e-12 bounds the distance of value
# iteration's values from V* by γθ/(1 − γ) ≈ 1e-10, well inside the 1e-8 asserted.
GAMMA = 0.99
THETA = 1e-12


@pytest.mark.parametrize("build", [lambda: mdp.frozen_lake("8x8", True), mdp.cliff_walking], ids=["frozenlake8x8", "cliff"])
def test_every_method_agrees_with_the_exact_linear_solve(build) -> None:
    game = mdp.with_gamma(build(), GAMMA)
    pi = policy_iteration(game)
    optimal = pi.values
    assert 1 < pi.iterations < 20  # a finite number of policies, then stable
    np.testing.assert_allclose(exact_policy_evaluation(game, pi.policy).values, optimal, rtol=0, atol=1e-12)
    assert pi.residual < 1e-12  # V^{π*} is the fixed point of the optimality operator
    solutions = [
        value_iteration(game, theta=THETA),
        modified_policy_iteration(game, k=5, theta=THETA),
        modified_policy_iteration(game, k=1, theta=THETA),  # N = 1 is value iteration
        policy_iteration(game, evaluation="iterative", theta=THETA),
    ]
    for solution in solutions:
        np.testing.assert_allclose(solution.values, optimal, rtol=0, atol=1e-8)
        # The greedy policy each returns is optimal: its exact value is V*.
        np.testing.assert_allclose(exact_policy_evaluation(game, solution.policy).values, optimal, rtol=0, atol=1e-8)
        assert solution.value(game.initial) == pytest.approx(pi.value(game.initial), abs=1e-8)
    # With N = 1 the iterates are value iteration's; its stopping test max |T V_k − V_k| < θ is value iteration's
    # test on V_{k+1} − V_k, made before the sweep that would compute V_{k+1}: one sweep fewer.
    assert solutions[2].sweeps == solutions[0].sweeps - 1
    # Iterative policy evaluation (Algorithm 6) of the optimal and of the uniform policy.
    uniform = np.asarray(game.action_masks[0], dtype=float) / game.num_actions[0]
    for policy in (pi.policy, uniform):
        iterative = policy_evaluation(game, policy, theta=THETA)
        np.testing.assert_allclose(iterative.values, exact_policy_evaluation(game, policy).values, rtol=0, atol=1e-8)
        # The residual of V_{k+1} is at most γθ in exact arithmetic; the uniform walk's values near −1000 on the
        # cliff add rounding of about 1e-13.
        assert iterative.residual < 2 * THETA and iterative.error_bound < 1e-8


def test_undiscounted_optima() -> None:
    """γ = 1: FrozenLake 4x4's best success probability 14/17 ≈ 0.8235 (by all three methods), CliffWalking's −13.

    The 13 steps of the cliff are the book's optimal path (Example 6.6): up, 11 right along the edge, down.
    """
    lake = mdp.frozen_lake("4x4")
    for solution in (policy_iteration(lake), value_iteration(lake, 1e-13), modified_policy_iteration(lake, 5, 1e-13)):
        assert solution.value(lake.initial) == pytest.approx(14 / 17, abs=1e-9)
    assert policy_iteration(lake).actions.tolist() == [0, 3, 3, 3, 0, -1, 0, -1, 3, 1, 0, -1, -1, 2, 1, -1]
    cliff = mdp.cliff_walking()
    best = policy_iteration(cliff)
    assert best.value(cliff.initial) == -13.0 and value_iteration(cliff).value(cliff.initial) == -13.0
    path, state = [], 36
    while not cliff.terminal[state]:
        path.append(int(best.actions[state]))
        state = int(np.argmax(cliff.transitions[state, path[-1]]))
    assert path == [0] + [1] * 11 + [2]


def test_taxi_and_blackjack_methods_agree() -> None:
    """Undiscounted: every method's values and the exact value of its greedy policy are V*.

    Taxi has many equally short routes, so the methods may pick different optimal actions; blackjack has no ties.
    """
    for game in (mdp.taxi(), mdp.blackjack()):
        reference = value_iteration(game, 1e-12)
        for solution in (reference, policy_iteration(game), modified_policy_iteration(game, 3, 1e-12)):
            np.testing.assert_allclose(solution.values, reference.values, rtol=0, atol=1e-9)
            np.testing.assert_allclose(exact_policy_evaluation(game, solution.policy).values, reference.values,
                                       rtol=0, atol=1e-9)
        if mdp.is_blackjack(game):
            assert np.array_equal(policy_iteration(game).actions, reference.actions)


# --- blackjack: Sutton & Barto's Figure 5.2 ---------------------------------------------------------------

# The optimal policy of Figure 5.2 (2nd ed.), transcribed as stick thresholds: the smallest player sum that
# sticks, by the dealer's card A, 2, ..., 10 (every sum from 12 up to the threshold − 1 hits).
#   usable ace:    A: 19, 2-8: 18, 9: 19, 10: 19   (soft 18 stands against 2..8 only)
#   no usable ace: A: 17, 2: 13, 3: 13, 4-6: 12, 7-10: 17
# The test asserts the exact DP policy of the MDP of gymnasium's sab rules, which has these boundaries in all
# 200 states. The figure comes from Monte Carlo ES, so near-ties are where a drawing of it can differ from the
# exact policy: the closest calls are hard 12 against a 4 (sticking better by 0.0025) and hard 16 against a 10
# (hitting better by 0.0065); soft 18 against an ace hits by 0.039.
FIGURE_5_2 = {
    True: [19, 18, 18, 18, 18, 18, 18, 18, 19, 19],
    False: [17, 13, 13, 12, 12, 12, 17, 17, 17, 17],
}


def test_blackjack_optimal_policy_is_figure_5_2() -> None:
    game = mdp.blackjack()
    solution = value_iteration(game, theta=1e-14)
    for ace, thresholds in FIGURE_5_2.items():
        for dealer, threshold in zip(range(1, 11), thresholds):
            for total in range(12, 22):
                expected = 0 if total >= threshold else 1  # 0 stick, 1 hit
                assert solution.actions[mdp.blackjack_state(total, dealer, ace)] == expected, (total, dealer, ace)
    q = solution.q
    gap = lambda total, dealer, ace=False: q[mdp.blackjack_state(total, dealer, ace), 0] - q[  # noqa: E731
        mdp.blackjack_state(total, dealer, ace), 1]
    assert gap(12, 4) == pytest.approx(0.00247, abs=1e-5) and gap(16, 10) == pytest.approx(-0.00647, abs=1e-5)
    assert gap(18, 1, True) == pytest.approx(-0.03931, abs=1e-5)
    # Hard sums below 12 always hit (the book's automatic hits) and a natural sticks.
    assert all(solution.actions[mdp.blackjack_state(t, d, False)] == 1 for t in range(4, 12) for d in range(1, 11))
    assert all(solution.actions[mdp.blackjack_state(21, d, True, True)] == 0 for d in range(1, 11))
    # The game's value under the optimal policy: about −4.3% per hand (hit/stick only, no doubling or splitting).
    assert solution.value(game.initial) == pytest.approx(-0.043113, abs=1e-6)


# --- errors and γ = 1 ------------------------------------------------------------------------------------------


def _loop(reward: float) -> MarkovGame:
    """One live state with an action that stays forever paying `reward`, and one that ends paying 0; γ = 1."""
    return MarkovGame([[[1, 0], [0, 1]], [[0, 1], [0, 1]]], [[[reward, 0.0], [0.0, 0.0]]], gamma=1.0,
                      initial=[1, 0], terminal=[False, True])


def test_gamma_one_values_that_are_not_finite() -> None:
    with pytest.raises(SolverError, match="never ends an episode from state 's0'"):
        exact_policy_evaluation(_loop(1.0), [[1, 0], [1, 0]])
    with pytest.raises(SolverError, match="did not reach theta"):
        value_iteration(_loop(1.0), max_sweeps=500)
    # A loop that earns nothing is worth 0, and the optimum takes it or the exit (both 0).
    assert exact_policy_evaluation(_loop(0.0), [[1, 0], [1, 0]]).values.tolist() == [0.0, 0.0]
    assert exact_policy_evaluation(_loop(-1.0), [[0, 1], [0, 1]]).values.tolist() == [0.0, 0.0]
    assert value_iteration(_loop(-1.0)).actions.tolist() == [1, -1]


def test_bad_input_raises_typed_errors(tiny: MarkovGame) -> None:
    with pytest.raises(SolverError, match="2 players: the MDP solvers need a one-player game"):
        value_iteration(markov_game("grid_game"))
    with pytest.raises(SolverError, match="theta must be a positive number"):
        value_iteration(tiny, theta=0.0)
    with pytest.raises(SolverError, match="k must be a positive integer"):
        modified_policy_iteration(tiny, k=0)
    with pytest.raises(SolverError, match="evaluation must be"):
        policy_iteration(tiny, evaluation="approximate")
    with pytest.raises(SolverError, match="unknown method"):
        solve_mdp(tiny, "q-learning")
    with pytest.raises(PolicyError, match="shape"):
        policy_evaluation(tiny, [[1.0, 0.0]])
    assert METHODS == ("value-iteration", "policy-iteration", "modified-policy-iteration", "policy-evaluation")
    assert solve_mdp(tiny, "policy-evaluation", theta=1e-12).values[0] == pytest.approx(14.0, abs=1e-9)


# --- soft (maximum-entropy) dynamic programming ---------------------------------------------------

def _one_state(rewards, gamma):
    """One live state whose actions all loop back to it, paying `rewards`."""
    n = len(rewards)
    return MarkovGame(np.ones((1, n, 1)), np.asarray(rewards, dtype=float).reshape(1, 1, n), gamma=gamma,
                      initial=[1.0], terminal=[False], players=["agent_0"])


@pytest.mark.parametrize("alpha", [0.05, 0.5, 2.0])
def test_soft_methods_reach_the_closed_form_of_a_one_state_mdp(alpha):
    # V = α log Σ_a exp((r_a + γ V)/α) = γ V + α log Σ_a exp(r_a/α), so V = α log Σ exp(r_a/α) / (1 − γ),
    # and the soft-optimal policy is the Boltzmann distribution of the rewards.
    rewards, gamma = [1.0, 0.5, -0.2], 0.9
    game = _one_state(rewards, gamma)
    exact = alpha * np.log(np.exp(np.asarray(rewards) / alpha).sum()) / (1 - gamma)
    boltzmann = np.exp(np.asarray(rewards) / alpha) / np.exp(np.asarray(rewards) / alpha).sum()
    for solution in (soft_value_iteration(game, alpha, theta=1e-12), soft_policy_iteration(game, alpha)):
        assert solution.values[0] == pytest.approx(exact, abs=1e-8)
        np.testing.assert_allclose(solution.policy[0], boltzmann, atol=1e-9)
        assert solution.residual < 1e-8


def test_soft_policy_evaluation_adds_the_entropy_to_the_reward():
    game = _one_state([1.0, 0.0], gamma=0.5)
    policy = np.array([[0.25, 0.75]])
    entropy = -(0.25 * np.log(0.25) + 0.75 * np.log(0.75))
    solution = soft_policy_evaluation(game, policy, temperature=2.0)
    assert solution.values[0] == pytest.approx((0.25 + 2.0 * entropy) / 0.5)
    # Q_soft(s, a) = r(s, a) + γ V(s')
    np.testing.assert_allclose(solution.q[0], [1.0 + 0.5 * solution.values[0], 0.5 * solution.values[0]])


def test_soft_policy_iteration_tends_to_the_hard_optimum_as_the_temperature_falls():
    game = mdp.with_gamma(mdp.frozen_lake(), 0.95)
    hard = value_iteration(game, theta=1e-12)
    gaps = []
    for alpha in (1.0, 0.1, 0.01, 0.001):
        soft = soft_policy_iteration(game, alpha)
        np.testing.assert_allclose(soft.values, soft_value_iteration(game, alpha, theta=1e-12).values, atol=1e-8)
        # Entropy only adds value, at most α ln 4 a step: V* ≤ V_soft ≤ V* + α ln 4 / (1 − γ).
        assert np.all(soft.values >= hard.values - 1e-9)
        assert np.all(soft.values <= hard.values + alpha * np.log(4) / (1 - 0.95) + 1e-9)
        gaps.append(np.abs(soft.values - hard.values).max())
    assert gaps == sorted(gaps, reverse=True) and gaps[-1] < 0.01
    live = ~hard.terminal
    np.testing.assert_array_equal(soft.actions[live], hard.actions[live])
    # At α = 0.001 nearly all of each state's probability is on the hard-optimal actions (split where they tie).
    q = np.where(np.isnan(hard.q), -np.inf, hard.q)
    optimal = q >= q.max(axis=1, keepdims=True) - 1e-9
    assert (soft.policy * optimal)[live].sum(axis=1).min() > 0.99


def test_solve_mdp_runs_the_soft_methods_and_refuses_a_missing_one():
    game = mdp.with_gamma(mdp.frozen_lake(), 0.9)
    assert solve_mdp(game, "value-iteration", temperature=0.3).method == "soft-value-iteration"
    assert solve_mdp(game, "policy-iteration", temperature=0.3).method == "soft-policy-iteration"
    assert solve_mdp(game, "policy-evaluation", temperature=0.3).method == "soft-policy-evaluation"
    with pytest.raises(SolverError, match="no soft version"):
        solve_mdp(game, "modified-policy-iteration", temperature=0.3)
    with pytest.raises(SolverError, match="temperature"):
        soft_value_iteration(game, 0.0)
