"""games.nash: closed-form equilibria, NashConv, Gambit enumeration, (C)CE and learning dynamics."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from games.errors import PayoffError, PolicyError, SolverError
from games.nash import (
    METHODS,
    correlated_equilibrium,
    correlated_gains,
    fictitious_play,
    nash_conv,
    pure_equilibria,
    regret_matching,
    replicator_dynamics,
    solve_nash,
    zero_sum_lp,
)
from games.nash_dynamics import project_floored_simplex
from games.normal_form import NormalFormGame, matrix_game
from games.nash import gambit_available

needs_gambit = pytest.mark.skipif(not gambit_available(), reason="pygambit (the gambit extra) is not installed")


def _as_sets(result) -> set[tuple[float, ...]]:
    return {tuple(np.round(np.concatenate(e.strategies), 9)) for e in result.equilibria}


def _brute_nash_conv(payoffs: np.ndarray, strategies: list[np.ndarray]) -> float:
    """NashConv of a bimatrix profile from explicit sums (independent of games.nash)."""
    x, y = strategies
    a, b = payoffs
    return float(np.max(a @ y) - x @ a @ y + np.max(x @ b) - x @ b @ y)


# --- closed forms ---------------------------------------------------------------------------------


@needs_gambit
def test_rps_value_zero_and_uniform_equilibrium() -> None:
    value, row, column = zero_sum_lp(matrix_game("rps").payoffs[0])
    assert value == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(row, [1 / 3] * 3, atol=1e-9)
    np.testing.assert_allclose(column, [1 / 3] * 3, atol=1e-9)
    result = solve_nash(matrix_game("rps"), "enumerate")
    assert result.complete and len(result.equilibria) == 1
    np.testing.assert_allclose(np.concatenate(result.equilibria[0].strategies), [1 / 3] * 6, atol=1e-12)
    assert result.equilibria[0].payoffs == pytest.approx([0.0, 0.0], abs=1e-12)


@pytest.mark.parametrize(
    "method", ["lp", *(pytest.param(m, marks=needs_gambit) for m in ("enumerate", "lemke-howson", "simplicial", "logit", "gnm"))]
)
def test_biased_rps_equilibrium(method: str) -> None:
    result = solve_nash(matrix_game("biased_rps"), method)
    assert len(result.equilibria) == 1
    for strategy in result.equilibria[0].strategies:
        np.testing.assert_allclose(strategy, [1 / 16, 5 / 8, 5 / 16], atol=1e-6)


def test_zero_sum_lp_non_square_value_and_optimal_strategies() -> None:
    # Row mixes (1/2, 1/2) and guarantees 1/2 against both columns; column 2 is dominated.
    a = np.array([[1.0, 0.0, 2.0], [0.0, 1.0, 2.0]])
    value, row, column = zero_sum_lp(a)
    assert value == pytest.approx(0.5)
    np.testing.assert_allclose(row, [0.5, 0.5], atol=1e-9)
    np.testing.assert_allclose(column, [0.5, 0.5, 0.0], atol=1e-9)
    assert row.min() >= 0 and column.min() >= 0 and row.sum() == pytest.approx(1.0)


@needs_gambit
def test_battle_of_sexes_has_exactly_three_equilibria() -> None:
    result = solve_nash(matrix_game("battle_of_sexes"), "enumerate")
    assert result.complete and result.method == "enumerate"
    assert _as_sets(result) == {(1, 0, 1, 0), (0.6, 0.4, 0.4, 0.6), (0, 1, 0, 1)}
    payoffs = sorted(tuple(round(v, 12) for v in e.payoffs) for e in result.equilibria)
    assert payoffs == [(1.2, 1.2), (2.0, 3.0), (3.0, 2.0)]


@needs_gambit
def test_prisoners_dilemma_single_defect_defect() -> None:
    for method in ("enumerate", "pure", "lemke-howson"):
        result = solve_nash(matrix_game("prisoners_dilemma"), method, all_equilibria=True)
        assert _as_sets(result) == {(0, 1, 0, 1)}, method
        assert result.equilibria[0].payoffs == [1.0, 1.0]
    assert pure_equilibria(matrix_game("prisoners_dilemma")) == [(1, 1)]


def test_uniform_rps_nash_conv_is_zero() -> None:
    result = nash_conv(matrix_game("rps"), [[1 / 3] * 3, [1 / 3] * 3])
    assert result.nash_conv == pytest.approx(0.0, abs=1e-15)
    assert result.exploitability == pytest.approx(0.0, abs=1e-15)


def test_hand_computed_nash_conv() -> None:
    # Battle of the sexes, both uniform: values 1.25 each; player 0's best response (bach) gets
    # (3 + 0) / 2 = 1.5, player 1's (stravinsky) gets (0 + 3) / 2 = 1.5: NashConv 0.5.
    result = nash_conv(matrix_game("battle_of_sexes"), [[0.5, 0.5], [0.5, 0.5]])
    assert result.values == pytest.approx([1.25, 1.25])
    assert result.best_response_values == pytest.approx([1.5, 1.5])
    assert result.nash_conv == pytest.approx(0.5)
    assert result.exploitability == pytest.approx(0.25)
    # RPS, rock against paper: rock loses 1 and could win 1 (scissors): gain 2; paper gains 0.
    result = nash_conv(matrix_game("rps"), [[1, 0, 0], [0, 1, 0]])
    assert result.values == [-1.0, 1.0]
    assert result.gains == [2.0, 0.0]
    assert result.nash_conv == 2.0 and result.exploitability == 1.0


@pytest.mark.parametrize(
    ("profile", "message"),
    [
        ([[1 / 3] * 3], "1 strategies, expected 2"),
        ([[1 / 3] * 3, [0.5, 0.5]], "player 1"),
        ([[0.5, 0.6, -0.1], [1 / 3] * 3], "player 0 gives action 2 the negative probability"),
        ([[1 / 3] * 3, [0.3, 0.3, 0.3]], "player 1 sums to 0.9"),
        ([[np.nan, 0.5, 0.5], [1 / 3] * 3], "player 0"),
    ],
)
def test_nash_conv_rejects_profiles_that_do_not_fit(profile, message: str) -> None:
    with pytest.raises(PolicyError, match=message):
        nash_conv(matrix_game("rps"), profile)


def test_lp_refuses_general_sum_and_unknown_methods() -> None:
    with pytest.raises(SolverError, match="lp applies to two-player zero-sum games; game 'chicken' is general-sum"):
        solve_nash(matrix_game("chicken"), "lp")
    with pytest.raises(SolverError, match="unknown Nash method"):
        solve_nash(matrix_game("rps"), "simplex")
    with pytest.raises(SolverError, match="lemke-howson applies to two-player"):
        solve_nash(NormalFormGame(np.zeros((3, 2, 2, 2))), "lemke-howson")
    with pytest.raises(SolverError, match="iterations"):
        solve_nash(matrix_game("rps"), "fictitious-play", iterations=0)


def test_zero_sum_lp_rejects_bad_matrices() -> None:
    for bad in ([[1.0, np.nan]], [[]], [1.0, 2.0], [[1.0, np.inf], [0.0, 1.0]]):
        with pytest.raises(PayoffError):
            zero_sum_lp(bad)


@needs_gambit
def test_auto_picks_lp_for_zero_sum_and_enumeration_for_bimatrix() -> None:
    assert solve_nash(matrix_game("matching_pennies")).method == "lp"
    first = solve_nash(matrix_game("battle_of_sexes"))
    assert first.method == "enumerate" and len(first.equilibria) == 1 and not first.complete
    every = solve_nash(matrix_game("battle_of_sexes"), all_equilibria=True)
    assert every.complete and len(every.equilibria) == 3
    # With all_equilibria a zero-sum game is enumerated too (the LP gives one pair only).
    assert solve_nash(matrix_game("rps"), all_equilibria=True).method == "enumerate"


@needs_gambit
def test_every_method_returns_equilibria_of_chicken() -> None:
    game = matrix_game("chicken")
    for method in METHODS:
        if method == "lp":
            continue
        result = solve_nash(game, method, iterations=3000)
        assert result.equilibria, method
        for e in result.equilibria:
            gap = _brute_nash_conv(game.payoffs, e.strategies)
            tol = 0.02 if method in ("regret-matching", "fictitious-play", "replicator") else 1e-6
            assert gap <= tol, (method, gap)
        assert result.to_dict()["method"] == (method if method != "auto" else "enumerate")


@needs_gambit
def test_to_dict_shape() -> None:
    document = solve_nash(matrix_game("battle_of_sexes"), "enumerate").to_dict()
    assert set(document) == {"method", "complete", "equilibria", "note"}
    assert document["equilibria"][1] == {"strategies": [[0.6, 0.4], [0.4, 0.6]], "payoffs": [1.2, 1.2]}


# --- degenerate games --------------------------------------------------------------------------------


@needs_gambit
def test_degenerate_game_lists_extreme_points_of_the_component() -> None:
    # The row player is indifferent everywhere; the column player matches the row's likelier
    # action. The equilibria form one connected set with extreme points (1,L), (1/2,L), (1/2,R), (0,R).
    game = NormalFormGame([[[1, 1], [1, 1]], [[1, 0], [0, 1]]])
    for rational in (True, False):
        result = solve_nash(game, "enumerate", rational=rational)
        assert result.complete
        assert _as_sets(result) == {(1, 0, 1, 0), (0.5, 0.5, 1, 0), (0.5, 0.5, 0, 1), (0, 1, 0, 1)}
        assert "degenerate" in result.note and "extreme points" in result.note


@needs_gambit
def test_continuum_of_equilibria_all_profiles() -> None:
    # A constant game: every profile is an equilibrium; the extreme points are the 4 pure profiles.
    game = NormalFormGame(np.ones((2, 2, 2)))
    result = solve_nash(game, "enumerate")
    assert _as_sets(result) == {(1, 0, 1, 0), (1, 0, 0, 1), (0, 1, 1, 0), (0, 1, 0, 1)}
    assert "degenerate" in result.note
    assert len(pure_equilibria(game)) == 4
    for method in ("lemke-howson", "simplicial", "gnm", "logit", "lp", "regret-matching"):
        assert solve_nash(game, method, iterations=10).equilibria, method


@needs_gambit
def test_nondegenerate_note_says_all() -> None:
    assert solve_nash(matrix_game("battle_of_sexes"), "enumerate").note.startswith("all 3 equilibria")


# --- N players ------------------------------------------------------------------------------------------


def _three_player_game() -> NormalFormGame:
    rng = np.random.default_rng(7)
    return NormalFormGame(rng.integers(-3, 4, size=(3, 2, 2, 2)).astype(float))


@needs_gambit
def test_three_player_enumeration_and_gnm_give_equilibria() -> None:
    game = _three_player_game()
    every = solve_nash(game, "enumerate")
    assert every.complete and every.equilibria
    pure = set(pure_equilibria(game))
    listed_pure = {
        tuple(int(np.argmax(s)) for s in e.strategies)
        for e in every.equilibria
        if all(np.isclose(s.max(), 1.0) for s in e.strategies)
    }
    assert pure <= listed_pure  # enumeration finds every pure equilibrium
    for result in (every, solve_nash(game, "gnm"), solve_nash(game, "logit"), solve_nash(game)):
        for e in result.equilibria:
            assert nash_conv(game, e.strategies).nash_conv <= 1e-6 * 6


# --- property tests ---------------------------------------------------------------------------------------


@st.composite
def _zero_sum_matrix(draw) -> np.ndarray:
    rows = draw(st.integers(1, 8))
    cols = draw(st.integers(1, 8))
    entries = draw(st.lists(st.integers(-9, 9), min_size=rows * cols, max_size=rows * cols))
    return np.array(entries, dtype=float).reshape(rows, cols)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(_zero_sum_matrix())
@example(np.arange(64, dtype=float).reshape(8, 8) % 7 - 3)  # the largest size, degenerate
@example(np.random.default_rng(1).normal(size=(8, 8)))  # the largest size, floating-point
@needs_gambit
def test_lp_value_equals_value_of_every_enumerated_equilibrium(matrix: np.ndarray) -> None:
    value, row, column = zero_sum_lp(matrix)
    # The LP strategies guarantee the value from both sides.
    assert float((row @ matrix).min()) >= value - 1e-9
    assert float((matrix @ column).max()) <= value + 1e-9
    result = solve_nash(NormalFormGame(np.stack([matrix, -matrix])), "enumerate")
    assert result.equilibria
    for equilibrium in result.equilibria:
        assert equilibrium.payoffs[0] == pytest.approx(value, abs=1e-9)


@st.composite
def _bimatrix(draw) -> np.ndarray:
    rows = draw(st.integers(1, 4))
    cols = draw(st.integers(1, 4))
    size = 2 * rows * cols
    integers = draw(st.booleans())  # integer payoffs are often degenerate; floats rarely are
    if integers:
        entries = draw(st.lists(st.integers(-3, 3), min_size=size, max_size=size))
    else:
        entries = draw(st.lists(st.floats(-10, 10, allow_nan=False, width=32), min_size=size, max_size=size))
    return np.array(entries, dtype=float).reshape(2, rows, cols)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(_bimatrix())
@needs_gambit
def test_every_returned_equilibrium_has_zero_nash_conv(payoffs: np.ndarray) -> None:
    game = NormalFormGame(payoffs)
    scale = max(1.0, float(payoffs.max() - payoffs.min()))
    enumerated = solve_nash(game, "enumerate")
    assert enumerated.equilibria  # every finite game has one
    for method_result in (enumerated, solve_nash(game, "lemke-howson", all_equilibria=True), solve_nash(game, "pure")):
        for e in method_result.equilibria:
            assert _brute_nash_conv(payoffs, e.strategies) < 1e-8 * scale
            assert all(abs(s.sum() - 1) < 1e-12 and s.min() >= 0 for s in e.strategies)
    # Every pure equilibrium is an extreme equilibrium, so enumeration lists it.
    assert {(int(np.argmax(e.strategies[0])), int(np.argmax(e.strategies[1]))) for e in enumerated.equilibria} >= set(
        pure_equilibria(game)
    )


# --- correlated equilibria ---------------------------------------------------------------------------------


def _check_ce_constraints(game: NormalFormGame, mu: np.ndarray, coarse: bool) -> float:
    """Largest deviation gain, by explicit loops over joint actions (independent of games.nash)."""
    worst = -np.inf
    for p in range(game.num_players):
        for deviation in range(game.num_actions[p]):
            if coarse:
                gain = 0.0
                for joint in itertools.product(*(range(n) for n in game.num_actions)):
                    moved = joint[:p] + (deviation,) + joint[p + 1 :]
                    gain += mu[joint] * (game.payoffs[p][moved] - game.payoffs[p][joint])
                worst = max(worst, gain)
                continue
            for recommended in range(game.num_actions[p]):
                gain = 0.0
                for joint in itertools.product(*(range(n) for n in game.num_actions)):
                    if joint[p] != recommended:
                        continue
                    moved = joint[:p] + (deviation,) + joint[p + 1 :]
                    gain += mu[joint] * (game.payoffs[p][moved] - game.payoffs[p][joint])
                worst = max(worst, gain)
    return worst


@needs_gambit
def test_correlated_equilibrium_of_chicken_beats_nash_welfare() -> None:
    game = matrix_game("chicken")
    best_nash = max(sum(e.payoffs) for e in solve_nash(game, "enumerate").equilibria)
    assert best_nash == pytest.approx(5.0)
    mu, payoffs = correlated_equilibrium(game)
    # The classic CE: 1/3 on each of (dare, chicken), (chicken, dare), (chicken, chicken).
    np.testing.assert_allclose(mu, [[0, 1 / 3], [1 / 3, 1 / 3]], atol=1e-9)
    assert payoffs.sum() >= best_nash
    assert payoffs.sum() == pytest.approx(16 / 3)
    assert _check_ce_constraints(game, mu, coarse=False) <= 1e-9
    assert correlated_gains(game, mu) <= 1e-9
    cce, cce_payoffs = correlated_equilibrium(game, coarse=True)
    assert _check_ce_constraints(game, cce, coarse=True) <= 1e-9
    assert correlated_gains(game, cce, coarse=True) <= 1e-9
    assert cce_payoffs.sum() >= payoffs.sum() - 1e-9  # every CE is a CCE
    assert mu.sum() == pytest.approx(1.0) and mu.min() >= 0


def test_cce_constraints_on_a_three_player_game() -> None:
    game = _three_player_game()
    for coarse in (False, True):
        mu, _ = correlated_equilibrium(game, coarse=coarse)
        assert mu.shape == (2, 2, 2)
        assert _check_ce_constraints(game, mu, coarse) <= 1e-9


# --- learning dynamics ---------------------------------------------------------------------------------------


def test_regret_matching_converges_in_zero_sum_and_to_cce_in_general_sum() -> None:
    game = matrix_game("biased_rps")
    first = regret_matching(game, 4000)
    assert nash_conv(game, first.strategies).nash_conv < 1.0  # payoff range 100
    again = regret_matching(game, 4000)
    for a, b in zip(first.strategies, again.strategies):
        np.testing.assert_array_equal(a, b)  # deterministic
    chicken = matrix_game("chicken")
    joint = regret_matching(chicken, 4000).joint
    assert correlated_gains(chicken, joint, coarse=True) < 0.01
    sampled = regret_matching(chicken, 4000, rng=np.random.default_rng(0))
    assert sampled.joint.sum() == pytest.approx(1.0)
    assert correlated_gains(chicken, sampled.joint, coarse=True) < 0.05


def test_fictitious_play_converges_in_matching_pennies() -> None:
    result = fictitious_play(matrix_game("matching_pennies"), 4000)
    for strategy in result.strategies:
        np.testing.assert_allclose(strategy, [0.5, 0.5], atol=0.01)


def test_projected_replicator_keeps_the_floor_and_solves_prisoners_dilemma() -> None:
    game = matrix_game("prisoners_dilemma")
    result = replicator_dynamics(game, 3000, step=0.1, projected=True, gamma=0.01)
    for strategy in result.last_strategies:
        assert strategy.min() >= 0.01 / 2 - 1e-15
        assert strategy[1] == pytest.approx(1 - 0.005, abs=1e-9)  # defect, up to the floor
    with pytest.raises(SolverError):
        replicator_dynamics(game, 10, step=-1.0)


def test_floored_simplex_projection() -> None:
    y = project_floored_simplex(np.array([0.9, 0.2, -0.1]), 0.05)
    # The projection is max(x - theta, floor) with theta making the sum 1: theta = 0.075 gives
    # [0.825, 0.125, max(-0.175, 0.05)] = [0.825, 0.125, 0.05].
    np.testing.assert_allclose(y, [0.825, 0.125, 0.05], atol=1e-12)
    assert y.sum() == pytest.approx(1.0)


def test_large_games_are_refused_before_the_work_starts():
    """Enumeration and the dense CE LP of a 300 x 300 bimatrix are refused in one line, at once."""
    import time

    from games.nash_lp import correlated_equilibrium as ce_lp

    rng = np.random.default_rng(0)
    game = NormalFormGame(rng.random((2, 300, 300)))
    start = time.perf_counter()
    with pytest.raises(SolverError, match=r"enumeration is exponential.*\[300, 300\].*use method lemke-howson") as info:
        solve_nash(game, method="enumerate")
    assert "\n" not in str(info.value)
    with pytest.raises(SolverError, match=r"correlated-equilibrium LP .* 90000 variables and 179400 constraints.*--coarse"):
        ce_lp(game)
    three = NormalFormGame(rng.random((3, 5, 5, 5)))
    with pytest.raises(SolverError, match=r"\[5, 5, 5\].*use method gnm"):
        solve_nash(three, method="enumerate")
    assert time.perf_counter() - start < 2.0


@needs_gambit
def test_a_gambit_call_past_its_time_limit_is_stopped_with_one_typed_line():
    import time

    # simpdiv from the uniform profile runs for minutes on this 10 x 10 game (its grid refines slowly).
    game = NormalFormGame(np.random.default_rng(1).random((2, 10, 10)), name="slow")
    start = time.perf_counter()
    with pytest.raises(SolverError, match=r"gambit's simpdiv did not finish within 0\.5 s on game 'slow'"):
        solve_nash(game, method="simplicial", time_limit=0.5)
    assert time.perf_counter() - start < 30


@needs_gambit
@pytest.mark.parametrize("method", ["enumerate", "lemke-howson", "logit", "gnm", "auto"])
def test_a_time_limited_gambit_call_gives_the_in_process_answer(method):
    game = matrix_game("battle_of_sexes")
    here = solve_nash(game, method=method, all_equilibria=method == "enumerate")
    child = solve_nash(game, method=method, all_equilibria=method == "enumerate", time_limit=30)
    assert child.note == here.note
    assert len(child.equilibria) == len(here.equilibria) >= 1
    for a, b in zip(child.equilibria, here.equilibria):
        for x, y in zip(a.strategies, b.strategies):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("limit", [0, -1, float("nan"), True, "5"])
def test_a_time_limit_that_is_not_a_positive_number_is_refused(limit):
    with pytest.raises(SolverError, match="time_limit must be a positive number"):
        solve_nash(matrix_game("rps"), method="pure", time_limit=limit)
