"""games.ratings: Bradley-Terry Elo fits (recovery, uncertainty, degenerate records) and incremental Elo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from games.errors import PayoffError, SolverError
from games.ratings import BETA, EloRating, expected_score, fit_elo

TRUE = np.array([-300.0, -100.0, 0.0, 150.0, 250.0])  # mean 0, the fit's anchor


def _round_robin(games_per_pair: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = len(TRUE)
    wins = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            k = rng.binomial(games_per_pair, expected_score(TRUE[i], TRUE[j]))
            wins[i, j], wins[j, i] = k, games_per_pair - k
    return wins


def test_expected_score_is_the_elo_curve() -> None:
    assert expected_score(400.0, 0.0) == pytest.approx(10 / 11)
    assert expected_score(0.0, 0.0) == 0.5
    assert expected_score(-200.0, 0.0) + expected_score(0.0, -200.0) == pytest.approx(1.0)


def test_recovers_known_ratings_within_their_stddev() -> None:
    fit = fit_elo(_round_robin(300, seed=1))
    assert fit.ratings.mean() == pytest.approx(0.0, abs=1e-9)
    z = (fit.ratings - TRUE) / fit.stddev
    assert np.all(np.abs(z) < 3.0), z
    assert np.all(fit.stddev > 5) and np.all(fit.stddev < 20)


def test_stddev_shrinks_like_one_over_root_games() -> None:
    small = fit_elo(_round_robin(100, seed=2))
    large = fit_elo(_round_robin(1600, seed=2))
    ratio = large.stddev / small.stddev
    np.testing.assert_allclose(ratio, 0.25, rtol=0.15)  # 16x the games -> a quarter of the sd


def test_two_players_closed_form() -> None:
    # 30 wins to 10: the MLE difference is 400 log10(3); var(d) = 1 / (beta^2 n p (1 - p)).
    fit = fit_elo([[0, 30], [10, 0]], prior_sd=1e7)
    assert fit.ratings[0] - fit.ratings[1] == pytest.approx(400 * math.log10(3), abs=1e-6)
    assert fit.ratings[0] == pytest.approx(-fit.ratings[1])
    sd_difference = 1 / (BETA * math.sqrt(40 * 0.75 * 0.25))
    assert fit.stddev[0] == pytest.approx(sd_difference / 2, rel=1e-6)  # r_0 = d / 2 around the mean


def test_draws_count_half_a_win_each_way() -> None:
    with_draws = fit_elo([[0, 10], [2, 0]], draws=[[0, 8], [8, 0]])
    as_wins = fit_elo([[0, 14], [6, 0]])
    np.testing.assert_allclose(with_draws.ratings, as_wins.ratings, atol=1e-9)
    even = fit_elo([[0, 0], [0, 0]], draws=[[0, 10], [10, 0]])
    np.testing.assert_allclose(even.ratings, [0.0, 0.0], atol=1e-9)


def test_player_who_never_lost_gets_a_finite_rating() -> None:
    wins = np.array([[0, 10, 8], [0, 0, 3], [0, 2, 0]], dtype=float)
    fit = fit_elo(wins, names=["ace", "b", "c"])
    assert np.all(np.isfinite(fit.ratings)) and np.all(np.isfinite(fit.stddev))
    assert int(np.argmax(fit.ratings)) == 0
    assert 300 < fit.ratings[0] - fit.ratings[1:].max() < 2000  # held by the prior, not infinite
    # A stronger prior pulls it in.
    assert fit_elo(wins, prior_sd=200.0).ratings[0] < fit.ratings[0]
    # Nobody played at all: everything is 0 +- the prior's projected sd.
    idle = fit_elo(np.zeros((3, 3)))
    np.testing.assert_allclose(idle.ratings, 0.0, atol=1e-9)
    np.testing.assert_allclose(idle.stddev, 1000.0 * math.sqrt(2 / 3), rtol=1e-9)


def test_offset_and_to_dict() -> None:
    fit = fit_elo(_round_robin(50, seed=3), names=list("abcde"), offset=1500.0)
    assert fit.ratings.mean() == pytest.approx(1500.0)
    document = fit.to_dict()
    assert document["names"] == list("abcde") and len(document["ratings"]) == 5 and len(document["stddev"]) == 5
    assert document["games"] == [200.0] * 5


@pytest.mark.parametrize(
    ("wins", "draws", "message"),
    [
        ([[0, 1, 2]], None, "square"),
        ([[0, -1], [1, 0]], None, "negative"),
        ([[1, 1], [1, 0]], None, "does not play itself"),
        ([[0, float("nan")], [1, 0]], None, "non-finite"),
        ([[0, 1], [1]], None, "ragged"),
        ([[0, 1], [1, 0]], [[0, 2], [1, 0]], "symmetric"),
        ([[0, 1], [1, 0]], [[0, 1, 1], [1, 0, 1], [1, 1, 0]], "3x3"),
        ([[0]], None, "at least 2"),
    ],
)
def test_bad_results_are_payoff_errors(wins, draws, message: str) -> None:
    with pytest.raises(PayoffError, match=message):
        fit_elo(wins, draws)


def test_incremental_elo_textbook_update() -> None:
    elo = EloRating(k_factor=32.0)
    assert elo.update("a", "b", 1.0) == (16.0, -16.0)
    # Now a is expected to win with 1 / (1 + 10^(-32/400)).
    e = 1 / (1 + 10 ** (-32 / 400))
    new_a, new_b = elo.update("a", "b", 0.5)
    assert new_a == pytest.approx(16 + 32 * (0.5 - e))
    assert new_b == pytest.approx(-16 - 32 * (0.5 - e))
    with pytest.raises(SolverError):
        elo.update("a", "a", 1.0)
    with pytest.raises(SolverError):
        elo.update("a", "b", 2.0)


def test_rating_deviation_is_glicko_and_shrinks() -> None:
    elo = EloRating(k_factor=None, initial_rd=350.0)
    elo.update("a", "b", 1.0)
    # Glicko-1 for one game between two new players (both 0 +- 350).
    g = 1 / math.sqrt(1 + 3 * BETA**2 * 350**2 / math.pi**2)
    information = BETA**2 * g**2 * 0.25
    rd = 1 / math.sqrt(1 / 350**2 + information)
    assert elo.deviation("a") == pytest.approx(rd) and elo.deviation("b") == pytest.approx(rd)
    assert elo.rating("a") == pytest.approx(BETA * rd**2 * g * 0.5)
    previous = elo.deviation("a")
    for _ in range(20):
        elo.update("a", "b", 0.5)
        assert elo.deviation("a") < previous
        previous = elo.deviation("a")
    drifting = EloRating(rd_drift=100.0)
    drifting.update("a", "b", 1.0)
    assert drifting.deviation("a") <= 350.0


def test_incremental_glicko_tracks_the_true_difference() -> None:
    rng = np.random.default_rng(0)
    strength = {"x": 200.0, "y": 0.0}
    elo = EloRating(k_factor=None)
    for _ in range(3000):
        score = float(rng.random() < expected_score(strength["x"], strength["y"]))
        elo.update("x", "y", score)
    difference = elo.rating("x") - elo.rating("y")
    # The RD of each rating is the uncertainty about it: the difference has sd ~ sqrt(2) RD.
    assert abs(difference - 200.0) < 3 * math.sqrt(2) * elo.deviation("x") + 10
    assert elo.deviation("x") < 15


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"prior_sd": 1e-300}, r"prior_sd must be a number in \[0.001, 1e\+09\]"),
        ({"prior_sd": float("nan")}, "prior_sd must be a number"),
        ({"offset": float("nan")}, "offset must be a finite number"),
        ({"offset": True}, "offset must be a finite number"),
    ],
)
def test_extreme_prior_and_offset_are_refused(kwargs, message):
    with pytest.raises(SolverError, match=message):
        fit_elo([[0, 3], [1, 0]], **kwargs)


@pytest.mark.parametrize(
    "wins, message",
    [
        ([["0", "3"], ["1", "0"]], "holds non-numbers"),
        ([[False, True], [True, False]], "holds non-numbers"),
        ([[0, 1e13], [1, 0]], r"wins\[0\]\[1\] is 1e\+13; counts above 1e\+12"),
    ],
)
def test_counts_must_be_numbers_of_sane_size(wins, message):
    with pytest.raises(PayoffError, match=message):
        fit_elo(wins)
