"""games.alpharank: agreement with OpenSpiel where it works, finite answers where it overflows."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from open_spiel.python.egt import alpharank as openspiel_alpharank
from scipy.special import logsumexp

from games.alpharank import _chain, _gth_linear, _gth_log, _tables, alpharank, log_fixation_constant, stationary_distribution
from games.errors import PayoffError, SolverError
from games.normal_form import NormalFormGame, matrix_game



def _openspiel_pi(tables: list[np.ndarray], alpha: float, m: int, local: bool = True) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its overflow warnings, where it still succeeds
        _, _, pi, _, _ = openspiel_alpharank.compute(tables, m=m, alpha=alpha, use_local_selection_model=local)
    return pi


def _balance_residual(game, alpha: float, m: int = 50, symmetric: bool = False, local: bool = False) -> float:
    """Largest |log inflow - log outflow| over states: 0 exactly at the stationary distribution."""
    tables, _ = _tables(game, symmetric)
    _, log_c, _ = _chain(tables, alpha, m, local and len(tables) == 1)
    log_pi = stationary_distribution(log_c, log=True)
    inflow = logsumexp(log_pi[:, None] + log_c, axis=0)
    outflow = log_pi + logsumexp(log_c, axis=1)
    return float(np.abs(inflow - outflow).max())


@pytest.mark.parametrize(
    ("name", "alpha"),
    [("rps", 1.0), ("biased_rps", 0.1), ("biased_rps", 1.0), ("prisoners_dilemma", 0.1), ("prisoners_dilemma", 1.0),
     ("battle_of_sexes", 0.01), ("stag_hunt", 0.1), ("shapley", 10.0), ("shapley", 100.0), ("matching_pennies", 5.0)],
)
def test_multipopulation_matches_openspiel(name: str, alpha: float) -> None:
    game = matrix_game(name)
    ours = alpharank(game, alpha=alpha, population_size=50)
    theirs = _openspiel_pi([game.payoffs[0], game.payoffs[1]], alpha, 50)
    np.testing.assert_allclose(ours.pi, theirs, atol=1e-8, rtol=0)
    assert ours.profiles == [(a, b) for a in range(game.num_actions[0]) for b in range(game.num_actions[1])]


def test_random_games_match_openspiel_single_and_multipopulation() -> None:
    rng = np.random.default_rng(0)
    for _ in range(3):
        matrix = rng.normal(size=(4, 4))
        for local in (True, False):
            for alpha in (0.3, 2.0):
                ours = alpharank([matrix], alpha=alpha, population_size=20, local=local)
                theirs = _openspiel_pi([matrix], alpha, 20, local)
                np.testing.assert_allclose(ours.pi, theirs, atol=1e-8, rtol=0)
        tables = [rng.normal(size=(3, 2, 2)) for _ in range(3)]
        ours = alpharank(tables, alpha=1.0, population_size=10)
        np.testing.assert_allclose(ours.pi, _openspiel_pi(tables, 1.0, 10), atol=1e-8, rtol=0)
    # A constant-sum single population (OpenSpiel uses its closed form; ours the general sum).
    m = matrix_game("biased_rps").payoffs[0]
    for local in (True, False):
        ours = alpharank([m], alpha=0.05, population_size=50, local=local)
        np.testing.assert_allclose(ours.pi, _openspiel_pi([m], 0.05, 50, local), atol=1e-8, rtol=0)


def test_no_overflow_where_openspiel_fails() -> None:
    pd = matrix_game("prisoners_dilemma")
    # OpenSpiel overflows on the single-population (symmetric) PD with its default local model.
    with pytest.raises(ValueError, match="infs or NaNs"):
        _openspiel_pi([pd.payoffs[0]], 100.0, 50, local=True)
    single = alpharank(pd, alpha=100.0, symmetric=True, local=True)
    assert single.pi.tolist() == [0.0, 1.0] and single.labels == [("cooperate",), ("defect",)]
    result = alpharank(pd, alpha=100.0)
    np.testing.assert_allclose(result.pi, _openspiel_pi([pd.payoffs[0], pd.payoffs[1]], 100.0, 50), atol=1e-12)
    assert np.all(np.isfinite(result.pi)) and result.pi.sum() == pytest.approx(1.0)
    assert result.labels[int(np.argmax(result.pi))] == ("defect", "defect")
    assert result.pi[3] == 1.0 and result.pi[:3].max() < 1e-300
    assert [c.labels for c in result.classes] == [[("defect", "defect")]]
    # Exactly stationary: log inflow equals log outflow at every state, tiny masses included.
    assert _balance_residual(pd, 100.0) < 1e-9

    brps = matrix_game("biased_rps")
    with pytest.raises(ValueError, match="infs or NaNs"):
        _openspiel_pi([brps.payoffs[0], brps.payoffs[1]], 10.0, 50)
    with pytest.raises(ValueError, match="infs or NaNs"):
        _openspiel_pi([brps.payoffs[0]], 10.0, 50, local=True)
    single = alpharank(brps, alpha=10.0, symmetric=True, local=True)
    assert np.all(np.isfinite(single.pi)) and single.pi.sum() == pytest.approx(1.0)
    assert _balance_residual(brps, 10.0, symmetric=True, local=True) < 1e-9
    result = alpharank(brps, alpha=10.0)
    assert np.all(np.isfinite(result.pi)) and result.pi.sum() == pytest.approx(1.0)
    assert _balance_residual(brps, 10.0) < 1e-9
    assert len(result.classes) == 1 and len(result.classes[0].profiles) == 9  # one cycle through all


@pytest.mark.parametrize("alpha", [1.0, 10.0, 100.0, 1e4])
def test_battle_of_sexes_two_classes(alpha: float) -> None:
    game = matrix_game("battle_of_sexes")
    if alpha == 1.0:
        with pytest.raises(ValueError, match="Expected 1 stationary distribution"):
            _openspiel_pi([game.payoffs[0], game.payoffs[1]], alpha, 50)
    result = alpharank(game, alpha=alpha)
    # The game is symmetric under swapping the players and relabelling the actions, so the two
    # pure equilibria carry equal mass; the miscoordinated profiles carry ~e^{-98 alpha}.
    np.testing.assert_allclose(result.pi, [0.5, 0.0, 0.0, 0.5], atol=1e-12)
    assert sorted(c.labels for c in result.classes) == [[("bach", "bach")], [("stravinsky", "stravinsky")]]
    assert [c.mass for c in result.classes] == pytest.approx([0.5, 0.5])
    assert _balance_residual(game, alpha) < 1e-9
    document = result.to_dict()
    assert len(document["classes"]) == 2 and document["classes"][0]["pi"] == [1.0]


def test_classes_of_a_cycle_and_of_a_coordination_game() -> None:
    # RPS: every profile is on an improvement cycle, one class holding all nine.
    rps = alpharank(matrix_game("rps"), alpha=100.0)
    assert len(rps.classes) == 1 and rps.classes[0].mass == pytest.approx(1.0)
    np.testing.assert_allclose(rps.pi, np.full(9, 1 / 9), atol=1e-12)
    # Stag hunt (this version): both pure equilibria lose 1 on the way out, equal mass.
    stag = alpharank(matrix_game("stag_hunt"), alpha=1000.0)
    assert sorted(c.labels for c in stag.classes) == [[("hare", "hare")], [("stag", "stag")]]


def test_alpha_zero_is_neutral_drift() -> None:
    result = alpharank(matrix_game("chicken"), alpha=0.0)
    np.testing.assert_allclose(result.pi, np.full(4, 0.25), atol=1e-12)


def test_single_population_symmetric_flag() -> None:
    result = alpharank(matrix_game("rps"), alpha=50.0, symmetric=True)
    assert result.single_population and result.profiles == [(0,), (1,), (2,)]
    np.testing.assert_allclose(result.pi, [1 / 3] * 3, atol=1e-12)
    pd = alpharank(matrix_game("prisoners_dilemma"), alpha=100.0, symmetric=True)
    assert pd.labels == [("cooperate",), ("defect",)] and pd.pi[1] == 1.0
    with pytest.raises(SolverError, match="symmetric"):
        alpharank(matrix_game("battle_of_sexes"), symmetric=True)


def test_bad_arguments() -> None:
    game = matrix_game("rps")
    for alpha in (-1.0, float("inf"), float("nan")):
        with pytest.raises(SolverError, match="alpha"):
            alpharank(game, alpha=alpha)
    with pytest.raises(SolverError, match="population size"):
        alpharank(game, population_size=1)
    with pytest.raises(PayoffError):
        alpharank([np.ones((2, 3))])
    with pytest.raises(PayoffError):
        alpharank([np.array([[0.0, np.nan], [1.0, 0.0]])])
    with pytest.raises(PayoffError):
        alpharank([np.ones((2, 2)), np.ones((2, 3))])


def test_fixation_probability_is_stable_and_exact() -> None:
    m = 50
    u = np.array([-1e4, -10.0, -1e-9, 0.0, 1e-9, 10.0, 1e4])
    log_rho = log_fixation_constant(u, m)
    assert np.all(np.isfinite(log_rho))
    # Against the textbook formula where it does not overflow.
    direct = (1 - np.exp(-u[1:6])) / np.where(u[1:6] == 0, 1.0, 1 - np.exp(-m * u[1:6]))
    direct[2] = 1 / m
    np.testing.assert_allclose(np.exp(log_rho[1:6]), direct, rtol=1e-6)
    assert log_rho[0] == pytest.approx(-(m - 1) * 1e4, rel=1e-12)  # (e^u - 1)/(e^{mu} - 1) ~ e^{-(m-1)u}
    assert log_rho[-1] == pytest.approx(0.0, abs=1e-12)


def test_gth_linear_and_log_agree_with_a_linear_solve() -> None:
    rng = np.random.default_rng(3)
    p = rng.random((6, 6))
    np.fill_diagonal(p, 0.0)
    p /= p.sum(axis=1, keepdims=True) * 2  # rows sum to 1/2; the diagonal holds the rest
    full = p + np.diag(1 - p.sum(axis=1))
    # pi (P - I) = 0 with sum pi = 1, by least squares.
    a = np.vstack([(full - np.eye(6)).T, np.ones(6)])
    expected = np.linalg.lstsq(a, np.r_[np.zeros(6), 1.0], rcond=None)[0]
    np.testing.assert_allclose(_gth_linear(p.copy()), expected, atol=1e-13)
    with np.errstate(divide="ignore"):
        log_p = np.log(p)
    np.testing.assert_allclose(np.exp(_gth_log(log_p)), expected, atol=1e-13)


def test_normal_form_game_three_players_and_labels() -> None:
    rng = np.random.default_rng(5)
    game = NormalFormGame(rng.normal(size=(3, 2, 3, 2)), actions=[["x", "y"], ["a", "b", "c"], ["u", "v"]])
    result = alpharank(game, alpha=2.0, population_size=10)
    assert len(result.pi) == 12 and result.labels[0] == ("x", "a", "u") and result.labels[-1] == ("y", "c", "v")
    np.testing.assert_allclose(result.pi, _openspiel_pi([game.payoffs[p] for p in range(3)], 2.0, 10), atol=1e-8)
    assert sum(c.mass for c in result.classes) <= 1.0 + 1e-12


def test_a_meta_game_too_large_for_the_dense_chain_is_refused_at_once():
    """A 300 x 300 bimatrix (90,000 profiles) is refused before its 60 GiB chain is allocated."""
    import time

    rng = np.random.default_rng(0)
    start = time.perf_counter()
    with pytest.raises(SolverError, match=r"alpha-rank over 90000 profiles \(payoff shape \[300, 300\]\).*at most 2500"):
        alpharank([rng.random((300, 300)), rng.random((300, 300))])
    assert time.perf_counter() - start < 1.0
    result = alpharank([rng.random((20, 20)), rng.random((20, 20))], alpha=1.0)
    assert result.pi.shape == (400,) and result.pi.sum() == pytest.approx(1.0, abs=1e-12)
