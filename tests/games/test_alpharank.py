"""games.alpharank: agreement with OpenSpiel where it works, finite answers where it overflows."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from open_spiel.python.egt import alpharank as openspiel_alpharank
from scipy.special import logsumexp

import games.alpharank as alpharank_module
from games.alpharank import (
    _chain,
    _gth_linear,
    _gth_log,
    _sparse_alpharank,
    _tables,
    alpharank,
    log_fixation_constant,
    stationary_distribution,
)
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
    """A 300 x 300 bimatrix is refused by the dense chain before its 60 GiB matrix is allocated, and a
    3 x 200^3 game by the sparse one before its ~67 GiB of mutations."""
    import time

    rng = np.random.default_rng(0)
    start = time.perf_counter()
    with pytest.raises(SolverError, match=r"alpha-rank over 90000 profiles \(payoff shape \[300, 300\]\).*at most 2500"):
        alpharank([rng.random((300, 300)), rng.random((300, 300))], method="dense")
    huge = np.broadcast_to(np.zeros(1), (200, 200, 200))
    with pytest.raises(SolverError, match=r"8000000 profiles .* needs about 6\d\.\d GiB for its sparse chain; the limit is 4 GiB"):
        alpharank([huge, huge, huge])
    assert time.perf_counter() - start < 2.0
    result = alpharank([rng.random((20, 20)), rng.random((20, 20))], alpha=1.0)
    assert result.pi.shape == (400,) and result.pi.sum() == pytest.approx(1.0, abs=1e-12)


# --- the sparse chain against the dense GTH -------------------------------------------------------------


def _assert_sparse_matches_dense(tables: list[np.ndarray], alpha: float, m: int = 50) -> tuple:
    """Sparse and dense agree: TV, every probability above 1e-250, every class mass and class distribution."""
    dense = alpharank(tables, alpha=alpha, population_size=m, method="dense")
    sparse = alpharank(tables, alpha=alpha, population_size=m, method="sparse")
    assert sparse.profiles == dense.profiles
    assert 0.5 * np.abs(dense.pi - sparse.pi).sum() < 1e-10
    visible = dense.pi > 1e-250
    np.testing.assert_allclose(sparse.pi[visible], dense.pi[visible], rtol=1e-9, atol=0)
    assert np.all(sparse.pi[~visible] < 1e-240)
    by_profiles = {tuple(c.profiles): c for c in sparse.classes}
    assert set(by_profiles) == {tuple(c.profiles) for c in dense.classes}
    for c in dense.classes:
        other = by_profiles[tuple(c.profiles)]
        assert other.mass == pytest.approx(c.mass, rel=1e-9, abs=1e-300)
        np.testing.assert_allclose(other.pi, c.pi, rtol=1e-9, atol=1e-300)
    return dense, sparse


@pytest.mark.parametrize("alpha", [0.1, 1.0, 10.0, 100.0])
def test_sparse_matches_dense_on_random_games(alpha: float) -> None:
    rng = np.random.default_rng(11)
    for shape in [(20, 20), (6, 6, 6), (3, 7)]:
        _assert_sparse_matches_dense([rng.random(shape) for _ in shape], alpha)


def test_sparse_matches_dense_on_games_with_several_attractors() -> None:
    bos = matrix_game("battle_of_sexes")
    dense, sparse = _assert_sparse_matches_dense([bos.payoffs[0], bos.payoffs[1]], 100.0)
    assert [c.mass for c in sparse.classes] == pytest.approx([0.5, 0.5], abs=1e-12)
    # Coordination on the diagonal of a random game: five attractors, masses from ~1 down to 1e-44 at alpha 1.
    rng = np.random.default_rng(0)
    a, b = rng.random((15, 15)), rng.random((15, 15))
    for i in range(4):
        a[i, i] += 2 + 0.3 * i
        b[i, i] += 2 + 0.1 * i
    for alpha in (1.0, 10.0, 100.0):
        dense, _ = _assert_sparse_matches_dense([a, b], alpha)
        assert len(dense.classes) == 5
    # Two copies of a coordination game swapped by a relabelling: twelve attractors, the two best with
    # exactly equal mass (0.5 each at alpha 100), graded masses at alpha 1.
    rng = np.random.default_rng(3)
    x, y, x2, y2 = (rng.random((6, 6)) for _ in range(4))
    for i in range(6):
        x[i, i] += 1 + 0.2 * i
        x2[i, i] += 1 + 0.1 * i
    tables = [np.block([[x, y], [y, x]]), np.block([[x2, y2], [y2, x2]])]
    for alpha in (1.0, 100.0):
        dense, sparse = _assert_sparse_matches_dense(tables, alpha)
        assert len(dense.classes) == 12
    assert sorted(c.profiles for c in sparse.classes[:2]) == [[(5, 5)], [(11, 11)]]
    assert [c.mass for c in sparse.classes[:2]] == pytest.approx([0.5, 0.5], abs=1e-12)


def test_sparse_matches_dense_where_leaving_an_attractor_takes_two_uphill_steps() -> None:
    """Three players score (number of others matching them)^2, plus 0.1 for action 0: from (0,0,0) the
    cheapest way into the basin of (1,1,1) is two losing moves (the second loses only 0.1)."""
    coords = np.indices((2, 2, 2))
    tables = []
    for p in range(3):
        matches = sum((coords[q] == coords[p]).astype(float) for q in range(3) if q != p)
        tables.append(matches**2 + 0.1 * (coords[p] == 0))
    masses = {}
    for alpha in (1.0, 3.0, 10.0, 100.0):
        dense, sparse = _assert_sparse_matches_dense(tables, alpha)
        assert sorted(c.profiles for c in dense.classes) == [[(0, 0, 0)], [(1, 1, 1)]]
        assert sparse.classes[0].profiles == [(0, 0, 0)]
        masses[alpha] = sparse.classes[1].mass
    # The loser's mass falls like e^{-c alpha}; its relative error is checked above wherever it is > 1e-250.
    assert 1e-7 < masses[1.0] < 1e-6 and 1e-20 < masses[3.0] < 1e-19 and 1e-64 < masses[10.0] < 1e-63
    # The same structure inside a noisy 4 x 4 x 4 game.
    rng = np.random.default_rng(2)
    big = [np.pad(t, [(0, 2)] * 3) + 0.05 * rng.random((4, 4, 4)) for t in tables]
    _assert_sparse_matches_dense(big, 100.0)


def test_sparse_matches_dense_with_ties() -> None:
    rng = np.random.default_rng(4)
    for shape in [(12, 12), (5, 5, 5)]:
        tables = [rng.integers(0, 3, shape).astype(float) for _ in shape]  # many zero-gain moves
        for alpha in (1.0, 100.0):
            _assert_sparse_matches_dense(tables, alpha)
    flat = [np.zeros((5, 5)), np.zeros((5, 5))]  # every move neutral: one class, uniform
    _, sparse = _assert_sparse_matches_dense(flat, 100.0)
    np.testing.assert_allclose(sparse.pi, np.full(25, 1 / 25), rtol=1e-12)


@pytest.mark.parametrize(("name", "alpha"), [("matching_pennies", 100.0), ("rps", 10.0), ("shapley", 100.0), ("prisoners_dilemma", 100.0)])
def test_sparse_matches_dense_on_matrix_games_and_large_classes(name: str, alpha: float, monkeypatch) -> None:
    game = matrix_game(name)
    _assert_sparse_matches_dense([game.payoffs[0], game.payoffs[1]], alpha)
    # Classes past DENSE_CLASS get their distribution by power iteration on the restricted chain
    # (matching pennies' class is a 4-cycle: the lazy step is what makes it converge).
    monkeypatch.setattr(alpharank_module, "DENSE_CLASS", 0)
    _assert_sparse_matches_dense([game.payoffs[0], game.payoffs[1]], alpha)
    rng = np.random.default_rng(2)  # no pure equilibrium: one sink class of 143 profiles
    dense, _ = _assert_sparse_matches_dense([rng.random((12, 12)), rng.random((12, 12))], 100.0)
    assert len(dense.classes) == 1 and len(dense.classes[0].profiles) == 143


def test_auto_method_and_sparse_errors(monkeypatch) -> None:
    rng = np.random.default_rng(6)
    tables = [rng.random((21, 21)), rng.random((21, 21))]  # 441 profiles: above SPARSE_ABOVE
    auto = alpharank(tables, alpha=10.0)
    np.testing.assert_array_equal(auto.pi, alpharank(tables, alpha=10.0, method="sparse").pi)
    assert 0.5 * np.abs(auto.pi - alpharank(tables, alpha=10.0, method="dense").pi).sum() < 1e-10
    with pytest.raises(SolverError, match="did not converge in 3 steps"):
        _sparse_alpharank(tables, 10.0, 50, 1e-13, max_iterations=3)
    with pytest.raises(SolverError, match="multi-population"):
        alpharank([rng.random((4, 4))], method="sparse")
    with pytest.raises(SolverError, match="method"):
        alpharank(tables, method="gmres")
    bos = matrix_game("battle_of_sexes")
    monkeypatch.setattr(alpharank_module, "MAX_BLOCKS", 2)  # two sink classes plus the transient block
    with pytest.raises(SolverError, match="has 2 sink classes; .* limited to 2 blocks"):
        alpharank(bos, method="sparse")
    single = alpharank([np.ones((1, 1)), np.ones((1, 1))], method="sparse")
    assert single.pi.tolist() == [1.0] and [c.profiles for c in single.classes] == [[(0, 0)]]
