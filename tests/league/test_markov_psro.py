"""PSRO over tabular Markov games (league.markov_psro): exact payoffs, stationary best responses, soccer's value."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import games
from games.markov import MarkovGame
from games.nash import zero_sum_lp
from games.markov_solvers import best_response, evaluate_profile, shapley_value_iteration
from league import markov_psro
from league.config import config_from_dict
from league.backends import MarkovBackend
from league.errors import LeagueError
from league.loop import League
from league.population import MarkovPolicy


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


# --- state-dependent action sets ---------------------------------------------------------------

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "markov_state_actions.json"


@pytest.fixture(scope="module")
def ragged():
    """A 2x2 stage game, then a 2x3 one, an absorbing 1x1 state: Shapley value 0.65 (tests/games/test_markov_solvers.py)."""
    return MarkovGame.from_json(EXAMPLE)


def test_initial_members_and_checks_respect_the_action_sets(ragged):
    backend = MarkovBackend("example", ragged)
    rng = np.random.default_rng(0)
    for how in ("uniform", "first_action", "random"):
        for seat in range(2):
            policy = backend.initial_policy(seat, how, rng)
            backend.check_policy(seat, policy, "member")
            table = np.asarray(policy.table)
            assert np.all(table[~ragged.action_masks[seat]] == 0)
    np.testing.assert_allclose(backend.initial_policy(1, "uniform", rng).table[1], [1 / 3] * 3)
    illegal = np.asarray(backend.initial_policy(1, "uniform", rng).table)
    illegal[2] = [0.5, 0.5, 0.0]  # toll offers the column player one action
    with pytest.raises(LeagueError, match="plays action 1 in state 2, where seat 1 does not have it"):
        backend.check_policy(1, MarkovPolicy(illegal.tolist()), "member x")


def test_psro_with_state_dependent_action_sets_reaches_the_shapley_value(ragged):
    shapley = shapley_value_iteration(ragged, epsilon=1e-12).value(ragged.initial)
    assert shapley == pytest.approx(0.65, abs=1e-11)
    backend = MarkovBackend("example", ragged)
    rng = np.random.default_rng(0)
    populations = [[backend.initial_policy(seat, "first_action", rng).table] for seat in range(2)]
    history = []
    for generation in range(6):
        table = backend.payoffs(populations)
        value, row, column = zero_sum_lp(table[0])
        mixtures = [markov_psro.mixture(populations[0], row), markov_psro.mixture(populations[1], column)]
        history.append((value, backend.exploitability(mixtures)["nash_conv"]))
        for seat in range(2):
            job = backend.best_response_job(seat, mixtures, seed=generation, own=mixtures[seat])
            answer = backend.best_response(job)
            policy = backend.member_policy(answer["policy"])
            backend.check_policy(seat, policy, "best response")  # never an illegal action
            populations[seat].append(policy.table)
    assert history[0][0] == pytest.approx(4.7, abs=1e-12)  # the first actions everywhere: 2 + 0.9·3
    # Generation 4 reaches the Shapley value exactly, and its mixtures are unexploitable.
    for value, nash_conv in history[4:]:
        assert value == pytest.approx(shapley, abs=1e-9)
        assert -1e-9 <= nash_conv < 1e-9
