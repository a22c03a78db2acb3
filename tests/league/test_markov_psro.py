"""PSRO over tabular Markov games (league.markov_psro): exact payoffs, stationary best responses, soccer's value."""

from __future__ import annotations

import numpy as np
import pytest

import games
from games.markov_solvers import best_response, evaluate_profile, shapley_value_iteration
from league import markov_psro
from league.config import config_from_dict
from league.errors import LeagueError
from league.loop import League


@pytest.fixture(scope="module")
def soccer():
    return games.model("markov/soccer?start_ball=A")


def _random_policy(model, seat, rng):
    return rng.dirichlet(np.ones(model.num_actions[seat]), size=model.num_states)


@pytest.mark.parametrize("seat", [0, 1])
def test_sparse_best_response_matches_the_dense_solver(soccer, seat):
    rng = np.random.default_rng(seat)
    opponent = _random_policy(soccer, 1 - seat, rng)
    placeholder = _random_policy(soccer, seat, rng)
    profile = [placeholder, opponent] if seat == 0 else [opponent, placeholder]
    reference_values, _ = best_response(soccer, profile, seat)
    ours = markov_psro._best_response(soccer, seat, opponent)
    played = [ours, opponent] if seat == 0 else [opponent, ours]
    value = evaluate_profile(soccer, played)[seat] @ soccer.initial
    assert value == pytest.approx(float(reference_values @ soccer.initial), abs=1e-9)


def test_pair_values_are_exact_policy_evaluations(soccer):
    rng = np.random.default_rng(3)
    first = [_random_policy(soccer, 0, rng) for _ in range(2)]
    second = [_random_policy(soccer, 1, rng)]
    table = markov_psro.pair_values(soccer, [first, second])
    for i in range(2):
        expected = evaluate_profile(soccer, [first[i], second[0]]) @ soccer.initial
        np.testing.assert_allclose(table[:, i, 0], expected, atol=1e-10)
    np.testing.assert_allclose(table[0], -table[1], atol=1e-12)  # zero-sum


def test_best_response_to_a_mixture_reports_its_exact_value_and_beats_its_candidates(soccer):
    rng = np.random.default_rng(4)
    members = [_random_policy(soccer, 1, rng) for _ in range(3)]
    weights = [0.5, 0.3, 0.2]
    candidates = [markov_psro._best_response(soccer, 0, m) for m in members]
    policy, value = markov_psro.best_response_to_mixture(soccer, 0, markov_psro.mixture(members, weights), candidates)
    policy = np.asarray(policy)
    exact = sum(w * evaluate_profile(soccer, [policy, m])[0] @ soccer.initial for w, m in zip(weights, members))
    assert value == pytest.approx(exact, abs=1e-9)
    for candidate in candidates:
        candidate_value = sum(w * evaluate_profile(soccer, [candidate, m])[0] @ soccer.initial for w, m in zip(weights, members))
        assert value >= candidate_value - 1e-9
    # Against one member the answer is that member's exact best response.
    single, single_value = markov_psro.best_response_to_mixture(soccer, 0, markov_psro.mixture(members[:1], [1.0]))
    reference, _ = best_response(soccer, [np.asarray(single), members[0]], 0)
    assert single_value == pytest.approx(float(reference @ soccer.initial), abs=1e-9)


def test_bad_member_tables_are_rejected(soccer):
    with pytest.raises(LeagueError, match="shape"):
        markov_psro.check_policy(soccer, 0, [[1.0, 0.0]], "member x")
    table = np.full((soccer.num_states, 5), 0.3)
    with pytest.raises(LeagueError, match="probability"):
        markov_psro.check_policy(soccer, 0, table.tolist(), "member x")


def test_soccer_psro_meta_game_value_approaches_the_shapley_value(tmp_path, soccer):
    shapley = shapley_value_iteration(soccer).value(soccer.initial)
    assert shapley == pytest.approx(0.13152, abs=1e-4)
    config = config_from_dict({"league": {"game": "markov/soccer?start_ball=A", "meta_solver": "nash",
                                          "oracle": "exact_br", "generations": 8, "seed": 0}})
    league = League.create(config, tmp_path / "soccer").run()
    first, last = league.history[0], league.history[-1]
    # Generation 0 (uniform against uniform) is far from the value; PSRO closes most of the gap in
    # 8 generations (bench/soccer_psro.py runs 30 and records the distance falling below 0.05).
    assert abs(first["meta_game_values"][0] - shapley) > 0.2
    assert abs(last["meta_game_values"][0] - shapley) < 0.1
    assert last["meta_game_values"][0] == pytest.approx(-last["meta_game_values"][1])
    assert last["exploitability_bound"].startswith("lower bound")
    assert all(e["exploitability"] >= -1e-9 for e in league.history)
    # Resumable like every league: the saved state reloads to the same payoffs.
    again = League.load(tmp_path / "soccer")
    np.testing.assert_array_equal(again.payoffs.values(), league.payoffs.values())
