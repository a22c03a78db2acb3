"""games.solution_concepts: strong Stackelberg equilibria and Pareto efficiency, against values derived by hand."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from games.errors import PayoffError, SolverError
from games.nash import correlated_equilibrium, gambit_available, pure_equilibria, solve_nash, zero_sum_lp
from games.normal_form import NormalFormGame, matrix_game
from games.solution_concepts import (
    pareto_efficiency,
    pareto_optimal_profiles,
    pareto_report,
    stackelberg,
)

# Conitzer & Sandholm (2006)'s example. Leader (row) Up/Down, follower (column) Left/Right:
#            Left    Right
#   Up      (2, 1)  (4, 0)
#   Down    (1, 0)  (3, 1)
COMMITMENT_HELPS = NormalFormGame(
    [[[2, 4], [1, 3]], [[1, 0], [0, 1]]], actions=[["up", "down"], ["left", "right"]], name="commitment"
)


def _swap(game: NormalFormGame) -> NormalFormGame:
    """The same game with the players' seats exchanged (row becomes column)."""
    return NormalFormGame([game.payoffs[1].T, game.payoffs[0].T])


# --- Stackelberg: committing helps -------------------------------------------------------------------------


def test_committing_to_a_mixed_strategy_beats_nash_and_pure_commitment() -> None:
    # By hand. Up strictly dominates Down for the row player (2 > 1, 4 > 3), so the only Nash
    # equilibrium is (Up, Left): leader 2, follower 1.
    # Committing to the pure Down makes the follower answer Right (1 > 0): leader 3.
    # Committing to x = P(Up): the follower gets x from Left and 1 - x from Right, so Right is a
    # best response iff x <= 1/2. Answered by Right the leader gets 4x + 3(1 - x) = 3 + x, at
    # most 3.5 at x = 1/2; answered by Left (x >= 1/2) it gets 2x + (1 - x) = 1 + x <= 2.
    # So the strong Stackelberg equilibrium is x = (1/2, 1/2), Right: leader 3.5, follower 1/2,
    # the follower indifferent and breaking the tie for the leader.
    result = stackelberg(COMMITMENT_HELPS, leader=0)
    np.testing.assert_allclose(result.commitment, [0.5, 0.5], atol=1e-12)
    assert result.response == 1
    assert result.leader_payoff == pytest.approx(3.5, abs=1e-12)
    assert result.follower_payoff == pytest.approx(0.5, abs=1e-12)
    assert result.follower_best_responses == [0, 1]
    assert result.response_values == [pytest.approx(2.0, abs=1e-12), pytest.approx(3.5, abs=1e-12)]
    assert (result.pure_commitment, result.pure_response, result.pure_leader_payoff) == (1, 1, 3.0)
    assert result.nash_method == ("enumerate" if gambit_available() else "pure")
    assert result.nash_leader_payoffs == [pytest.approx(2.0)]
    assert result.commitment_gain == pytest.approx(1.5, abs=1e-12)
    document = result.to_dict()
    assert document["commitment_actions"] == {"up": pytest.approx(0.5), "down": pytest.approx(0.5)}
    assert document["response_action"] == "right" and document["follower_best_responses"] == ["left", "right"]
    assert document["pure_commitment"] == {"action": "down", "response": "right", "leader_payoff": 3.0}
    assert document["nash"]["leader_payoffs"] == [pytest.approx(2.0)]


def test_the_column_player_as_leader_of_the_same_game() -> None:
    # By hand. The row player, now the follower, answers Up to every commitment (Up dominates),
    # so the column leader gets 1 from Left and 0 from Right: commit to Left, payoff 1, the same
    # as at the Nash equilibrium (Up, Left). The row player gets 2. Down is never a best response
    # of the follower, so the LP that makes it the reply is infeasible.
    result = stackelberg(COMMITMENT_HELPS, leader=1)
    assert (result.leader, result.follower) == (1, 0)
    np.testing.assert_allclose(result.commitment, [1.0, 0.0], atol=1e-12)
    assert result.response == 0 and result.follower_best_responses == [0]
    assert result.leader_payoff == pytest.approx(1.0) and result.follower_payoff == pytest.approx(2.0)
    assert result.response_values == [pytest.approx(1.0), None]
    assert result.commitment_gain == pytest.approx(0.0, abs=1e-12)


def test_leading_either_seat_is_the_same_problem() -> None:
    # Seating the leader as player 1 of the swapped game changes nothing; random games (fixed seed)
    # with ties (small integers) and without.
    rng = np.random.default_rng(7)
    for shape, integers in [((2, 3), True), ((3, 2), False), ((4, 4), True), ((3, 5), False)]:
        payoffs = rng.integers(-3, 4, size=(2, *shape)) if integers else rng.normal(size=(2, *shape))
        game = NormalFormGame(payoffs.astype(float))
        for leader in (0, 1):
            direct = stackelberg(game, leader=leader, compare_nash=False)
            swapped = stackelberg(_swap(game), leader=1 - leader, compare_nash=False)
            assert direct.leader_payoff == pytest.approx(swapped.leader_payoff, abs=1e-9)
            assert direct.follower_payoff == pytest.approx(swapped.follower_payoff, abs=1e-9)
            assert [v is None for v in direct.response_values] == [v is None for v in swapped.response_values]
            np.testing.assert_allclose(
                [v for v in direct.response_values if v is not None],
                [v for v in swapped.response_values if v is not None],
                atol=1e-9,
            )


def test_symmetric_chicken_gives_each_leader_the_same_commitment() -> None:
    # Chicken, row payoffs [[0, 4], [1, 3]] (dare, chicken), column payoffs the transpose.
    # Committing to x = P(dare): the follower gets 4 - 4x from dare and 3 - 2x from chicken, so it
    # chickens iff x >= 1/2; then the leader gets 4x + 3(1 - x) = 3 + x, at most 4 at x = 1. If the
    # follower dares (x <= 1/2) the leader gets 1 - x <= 1. So: dare, answered by chicken, (4, 1),
    # which is also the leader's best Nash equilibrium: committing gains nothing here.
    game = matrix_game("chicken")
    for leader in (0, 1):
        result = stackelberg(game, leader=leader)
        np.testing.assert_allclose(result.commitment, [1.0, 0.0], atol=1e-12)
        assert result.response == 1
        assert (result.leader_payoff, result.follower_payoff) == (pytest.approx(4.0), pytest.approx(1.0))
        assert max(result.nash_leader_payoffs) == pytest.approx(4.0)


def test_battle_of_the_sexes_leader_takes_its_favourite() -> None:
    # The leader commits to its favourite concert and the follower follows: leader 3, follower 2,
    # for either leader (the game is symmetric up to relabelling).
    game = matrix_game("battle_of_sexes")
    first, second = stackelberg(game, leader=0), stackelberg(game, leader=1)
    np.testing.assert_allclose(first.commitment, [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(second.commitment, [0.0, 1.0], atol=1e-12)
    for result in (first, second):
        assert result.leader_payoff == pytest.approx(3.0) and result.follower_payoff == pytest.approx(2.0)


# --- Stackelberg: zero-sum games -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("row_payoffs", "value", "maximin"),
    [
        # Matching pennies: value 0, maximin (1/2, 1/2).
        ([[1, -1], [-1, 1]], 0.0, [0.5, 0.5]),
        # Biased RPS: value 0, maximin (1/16, 5/8, 5/16) (OpenSpiel's matrix_brps).
        ([[0, -25, 50], [25, 0, -5], [-50, 5, 0]], 0.0, [1 / 16, 5 / 8, 5 / 16]),
        # A 2x3 game. With x = P(row 0) the columns pay 5x - 2, 2 - 3x and 2 - 2x; the lower
        # envelope peaks where the first two cross, x = 1/2, at 1/2 (the third pays 1 there).
        ([[3, -1, 0], [-2, 2, 2]], 0.5, [0.5, 0.5]),
    ],
)
def test_zero_sum_stackelberg_payoff_is_the_minimax_value(row_payoffs: list, value: float, maximin: list) -> None:
    a = np.array(row_payoffs, dtype=float)
    game = NormalFormGame([a, -a])
    lp_value, lp_row, lp_column = zero_sum_lp(a)
    assert lp_value == pytest.approx(value, abs=1e-9)
    result = stackelberg(game, leader=0)
    assert result.leader_payoff == pytest.approx(value, abs=1e-9)
    assert result.follower_payoff == pytest.approx(-value, abs=1e-9)
    # The maximin strategy is unique in each game, so the commitment must be it.
    np.testing.assert_allclose(result.commitment, maximin, atol=1e-9)
    np.testing.assert_allclose(result.commitment, lp_row, atol=1e-9)
    assert result.nash_method == "lp" and result.nash_leader_payoffs == [pytest.approx(value, abs=1e-9)]
    # Leading as the column player earns the column player's value, -value (the minimax theorem).
    column = stackelberg(game, leader=1)
    assert column.leader_payoff == pytest.approx(-value, abs=1e-9)
    assert column.leader_payoff == pytest.approx(solve_nash(game, "lp").equilibria[0].payoffs[1], abs=1e-9)
    np.testing.assert_allclose(column.commitment, lp_column, atol=1e-9)


# --- Stackelberg: general properties ------------------------------------------------------------------


def _two_row_commitment_value(leader_matrix: np.ndarray, follower_matrix: np.ndarray) -> float:
    """Exact strong-Stackelberg value of a leader with two actions, by checking every candidate commitment.

    With x = (t, 1 - t), each follower reply is a best response on an interval of t whose ends are
    0, 1 or a t where two replies pay the follower the same; the leader's payoff is linear in t
    there, so its best is at one of those points (where the follower breaks ties for the leader).
    """
    candidates = {0.0, 1.0}
    b = follower_matrix
    for j, k in itertools.combinations(range(b.shape[1]), 2):
        slope = (b[0, j] - b[0, k]) - (b[1, j] - b[1, k])
        if slope != 0:
            t = (b[1, k] - b[1, j]) / slope
            if 0.0 <= t <= 1.0:
                candidates.add(float(t))
    best = -np.inf
    for t in sorted(candidates):
        x = np.array([t, 1 - t])
        follower = x @ follower_matrix
        replies = np.flatnonzero(follower >= follower.max() - 1e-12)
        best = max(best, float(np.max(x @ leader_matrix[:, replies])))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_stackelberg_is_a_best_commitment_and_never_below_nash(seed: int) -> None:
    rng = np.random.default_rng(seed)
    payoffs = rng.integers(-4, 5, size=(2, 2, 3)).astype(float)
    game = NormalFormGame(payoffs)
    result = stackelberg(game, leader=0)
    a, b = payoffs
    follower = result.commitment @ b
    assert follower[result.response] >= follower.max() - 1e-9  # the reply is a best response
    assert result.leader_payoff == pytest.approx(float(result.commitment @ a[:, result.response]))
    assert result.leader_payoff == pytest.approx(_two_row_commitment_value(a, b), abs=1e-9)
    assert result.leader_payoff >= result.pure_leader_payoff - 1e-9
    for joint in pure_equilibria(game):
        assert result.leader_payoff >= a[joint] - 1e-9
    for v in result.nash_leader_payoffs:
        assert result.leader_payoff >= v - 1e-9


def test_stackelberg_refuses_what_it_does_not_apply_to() -> None:
    three = NormalFormGame(np.zeros((3, 2, 2, 2)), name="three")
    with pytest.raises(SolverError, match="needs a two-player game; game 'three' has 3 players"):
        stackelberg(three)
    for leader in (2, -1, True, "0"):
        with pytest.raises(SolverError, match="the leader must be player 0 or 1"):
            stackelberg(COMMITMENT_HELPS, leader=leader)


# --- Pareto -----------------------------------------------------------------------------------------------


def test_prisoners_dilemma_equilibrium_is_not_pareto_efficient() -> None:
    # Outcomes (C,C) (5,5), (C,D) (0,10), (D,C) (10,0), (D,D) (1,1). (D,D) is the only Nash
    # equilibrium and (C,C) pays both more, so it is not efficient; the other three are Pareto
    # optimal. (C,C) is efficient among mixed outcomes too: every outcome but (D,D) has total 10,
    # so no mixture gives both players 5 and one more.
    game = matrix_game("prisoners_dilemma")
    assert pareto_optimal_profiles(game) == [(0, 0), (0, 1), (1, 0)]
    defect, cooperate = pareto_efficiency(game, [[1, 1], [5, 5]])
    assert not defect.efficient_among_pure and not defect.efficient_among_mixed
    assert defect.dominated_by == (0, 0) and defect.improvement == [5.0, 5.0]
    assert cooperate.efficient_among_pure and cooperate.efficient_among_mixed
    assert cooperate.dominated_by is None and cooperate.improvement is None


def test_battle_of_the_sexes_pure_equilibria_are_efficient_and_the_mixed_one_is_not() -> None:
    # (B,B) pays (3,2) and (S,S) (2,3); no outcome gives the row player 3 except (B,B) and none the
    # column player 3 except (S,S), so both are efficient even among mixtures. The mixed equilibrium
    # (row B 3/5, column B 2/5) pays each 3*(3/5)(2/5) + 2*(2/5)(3/5) = 6/5, below both.
    game = matrix_game("battle_of_sexes")
    assert pareto_optimal_profiles(game) == [(0, 0), (1, 1)]
    report = pareto_report(game, [[3, 2], [2, 3], [6 / 5, 6 / 5]])
    first, second, mixed = report.verdicts
    assert first.efficient_among_pure and first.efficient_among_mixed
    assert second.efficient_among_pure and second.efficient_among_mixed
    assert not mixed.efficient_among_pure and mixed.dominated_by == (0, 0)  # both have welfare 5: the first
    document = report.to_dict()
    assert [p["actions"] for p in document["optimal_profiles"]] == [["bach", "bach"], ["stravinsky", "stravinsky"]]
    assert document["equilibria"][2]["dominated_by"] == {"profile": [0, 0], "actions": ["bach", "bach"],
                                                         "payoffs": [3.0, 2.0]}


def test_a_mixture_can_dominate_a_pure_optimal_outcome() -> None:
    # Outcomes (1,1), (3,0) / (0,3), (0,0). (1,1) is Pareto optimal among pure outcomes, but mixing
    # (3,0) and (0,3) dominates it. The LP that maximises the row payoff keeping both >= 1 puts 2/3
    # on (3,0) and 1/3 on (0,3) (the cheapest way to give the column player 1): (2, 1).
    game = NormalFormGame([[[1, 3], [0, 0]], [[1, 0], [3, 0]]])
    assert pareto_optimal_profiles(game) == [(0, 0), (0, 1), (1, 0)]
    (verdict,) = pareto_efficiency(game, [[1, 1]])
    assert verdict.efficient_among_pure and not verdict.efficient_among_mixed
    assert verdict.dominated_by is None
    np.testing.assert_allclose(verdict.improvement, [2.0, 1.0], atol=1e-9)


def test_every_outcome_of_a_zero_sum_game_is_pareto_optimal() -> None:
    game = matrix_game("rps")
    assert len(pareto_optimal_profiles(game)) == 9
    (verdict,) = pareto_efficiency(game, [[0, 0]])
    assert verdict.efficient_among_pure and verdict.efficient_among_mixed


def _brute_pareto(game: NormalFormGame) -> list[tuple[int, ...]]:
    """Pareto-optimal profiles by comparing every pair (independent of games.solution_concepts)."""
    profiles = list(itertools.product(*(range(n) for n in game.num_actions)))
    vectors = {j: game.payoffs[(slice(None), *j)] for j in profiles}
    return [
        i
        for i in profiles
        if not any(np.all(vectors[j] >= vectors[i]) and np.any(vectors[j] > vectors[i]) for j in profiles)
    ]


@pytest.mark.parametrize("seed", range(5))
def test_pareto_front_matches_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    # Few distinct values make ties and equal payoff vectors common.
    for shape in [(2, 4, 5), (3, 3, 2, 4)]:
        game = NormalFormGame(rng.integers(0, 4, size=shape).astype(float))
        assert pareto_optimal_profiles(game) == _brute_pareto(game)


def test_pareto_efficiency_rejects_bad_vectors() -> None:
    game = matrix_game("chicken")
    with pytest.raises(PayoffError, match="payoff vector 0 must be 2 finite numbers"):
        pareto_efficiency(game, [[1, 2, 3]])
    with pytest.raises(PayoffError, match="payoff vector 1 must be 2 finite numbers"):
        pareto_efficiency(game, [[1, 2], [np.nan, 0]])


# --- the welfare-maximising correlated equilibrium -----------------------------------------------------------


def test_welfare_correlated_equilibrium_of_chicken_by_hand() -> None:
    # Chicken: (dare, dare) (0,0), (dare, chicken) (4,1), (chicken, dare) (1,4), (chicken, chicken)
    # (3,3). Write mu = (a, b, c, d) in that order. The CE constraints: told "dare", the row
    # player must not prefer chicken: a(1 - 0) + b(3 - 4) = a - b <= 0; told "chicken":
    # c(0 - 1) + d(4 - 3) = d - c <= 0; likewise for the column player a <= c, d <= b. Welfare is
    # 5b + 5c + 6d; a only costs, so a = 0, b + c + d = 1 and welfare = 5 + d with d <= b, d <= c,
    # maximal at b = c = d = 1/3: welfare 16/3, each player 8/3. The best Nash equilibrium
    # welfare is 5 (either pure one; the mixed one, dare 1/2, pays 2 + 2 = 4).
    game = matrix_game("chicken")
    mu, payoffs = correlated_equilibrium(game)
    np.testing.assert_allclose(mu, [[0, 1 / 3], [1 / 3, 1 / 3]], atol=1e-9)
    np.testing.assert_allclose(payoffs, [8 / 3, 8 / 3], atol=1e-9)
    assert max(sum(game.payoffs[(slice(None), *j)]) for j in pure_equilibria(game)) == 5.0
    # The CE is not Pareto efficient: (chicken, chicken) pays both 3 > 8/3.
    (verdict,) = pareto_efficiency(game, [payoffs])
    assert not verdict.efficient_among_pure and verdict.dominated_by == (1, 1)
