"""PSRO over exact models: convergence, the reach-weighted mixture, exact payoffs, meta-solvers, backends, jobs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyspiel
import pytest

from league.config import config_from_dict, load_config, with_overrides
from league.errors import LeagueError
from league.loop import League
from league.backends import (
    BACKENDS,
    MarkovBackend,
    NormalFormBackend,
    OpenSpielBackend,
    exploitability_job,
    make_backend,
    mix_tables,
    payoff_block_job,
)
from league.meta_solvers import META_SOLVERS, meta_solver, solve_meta_game
from league.oracles import ORACLES, make_oracle
from league.payoffs import PayoffTable, exact_model, new_blocks, sequence_form
from league.population import MarkovPolicy, StrategyPolicy, TabularPolicy
from games.nash import gambit_available

needs_gambit = pytest.mark.skipif(not gambit_available(), reason="pygambit (the gambit extra) is not installed")

PRESETS = Path(__file__).resolve().parents[2] / "configs" / "league"


def _random_table(form, player: int, rng: np.random.Generator, pure_fraction: float = 0.0) -> dict:
    """A random mixed table of `player`; some rows pure, so that some states are never reached."""
    table = {}
    for key, legal in zip(form.keys[player], form.legal[player]):
        if rng.random() < pure_fraction:
            row = np.zeros(form.num_actions)
            row[rng.choice(np.flatnonzero(legal))] = 1.0
        else:
            row = rng.random(form.num_actions) * legal
            row /= row.sum()
        table[key] = row.tolist()
    return table


# --- convergence --------------------------------------------------------------------------------


def test_kuhn_exact_psro_reaches_the_equilibrium():
    config = with_overrides(load_config(PRESETS / "kuhn_psro_exact.yaml"), {"league.out": None})
    league = League.create(config).run()
    history = league.history
    # Generation 0 is the uniform policy: exploitability 11/24 (ANCHORS.md).
    assert history[0]["exploitability"] == pytest.approx(11 / 24, abs=1e-12)
    assert history[-1]["exploitability"] <= 1e-6
    first = next(e["generation"] for e in history if e["exploitability"] <= 1e-6)
    assert first <= 10
    # The meta-strategy mixture is an equilibrium, so it attains Kuhn's value -1/18 for player 0.
    assert history[-1]["values"][0] == pytest.approx(-1 / 18, abs=1e-9)
    # ... and the Nash meta-game value from the payoff table agrees with it.
    payoffs = league.payoffs.values()
    weights = league.meta_strategy
    assert float(weights[0] @ payoffs[0] @ weights[1]) == pytest.approx(-1 / 18, abs=1e-9)


def test_oracle_values_are_the_best_response_values_of_the_previous_meta_strategy():
    config = config_from_dict({"league": {"game": "openspiel/kuhn_poker", "generations": 4}})
    history = League.create(config).run().history
    for before, after in zip(history, history[1:]):
        # The oracle at g+1 best-responds to the meta-strategy of g, whose exploitability used
        # independent best responses: the two must give the same values.
        assert after["oracle_values"] == pytest.approx(before["best_response_values"], abs=1e-12)


def test_leduc_two_generations_from_uniform():
    config = with_overrides(load_config(PRESETS / "leduc_psro_exact.yaml"), {"league.generations": 2, "league.out": None})
    league = League.create(config).run()
    # Uniform Leduc has NashConv 4.747222 (ANCHORS.md).
    assert league.history[0]["nash_conv"] == pytest.approx(4.747222, abs=1e-6)
    assert [len(p) for p in league.populations] == [3, 3]
    assert league.payoffs.is_complete() and league.payoffs.exact.all()


def test_biased_rps_psro_finds_the_unique_equilibrium():
    config = with_overrides(load_config(PRESETS / "biased_rps_psro.yaml"), {"league.out": None})
    league = League.create(config).run()
    assert len(league.populations) == 1  # symmetric game: one shared population
    assert league.history[-1]["nash_conv"] <= 1e-9
    mixture = np.asarray(league.mixture(0))
    np.testing.assert_allclose(mixture, [1 / 16, 10 / 16, 5 / 16], atol=1e-9)


def test_rps_fictitious_self_play_reaches_nash_conv_0_01():
    config = with_overrides(load_config(PRESETS / "rps_fsp.yaml"), {"league.out": None})
    league = League.create(config).run()
    history = league.history
    assert league.stop_reason == "target_exploitability"
    assert history[-1]["nash_conv"] <= 0.01
    # Fictitious play from "rock" with lowest-index tie-breaking (exact ties: integer payoffs and
    # counts) first gets there at generation 17600, where the block stops.
    assert history[-1]["generation"] == 17600
    # ... and it is slow: NashConv 0.042 after the first block of 1000 (generations 5-1004).
    assert [e["generation"] for e in history[:5]] == [0, 1, 3, 4, 1004]
    assert 0.03 < history[4]["nash_conv"] < 0.05
    # Duplicates add copies, not members: three pure strategies, counts summing to the generations + 1.
    assert len(league.populations[0]) == 3
    assert league.populations[0].copies().sum() == 17601


def test_fictitious_self_play_equals_games_fictitious_play_on_biased_rps():
    from games.nash import fictitious_play
    from games.normal_form import matrix_game

    generations = 1500
    config = config_from_dict(
        {"league": {"game": "matrix/biased_rps", "meta_solver": "uniform", "generations": generations}}
    )
    league = League.create(config).run()
    reference = fictitious_play(matrix_game("biased_rps"), generations)
    # Uniform initial member + uniform weights over best responses = FP's empirical average.
    np.testing.assert_allclose(league.mixture(0), reference.strategies[0], atol=1e-12)
    nash_conv = [e["nash_conv"] for e in league.history]
    # FP converges like 1/sqrt(t) here (payoffs up to 50): about 0.45 at 1500 generations.
    assert 0.3 < nash_conv[-1] < 0.6
    assert nash_conv[-1] < 0.6 * nash_conv[400]


# --- the mixture ------------------------------------------------------------------------------------


def test_mixture_matches_openspiel_policy_aggregator_on_kuhn():
    from open_spiel.python import policy as openspiel_policy
    from open_spiel.python.algorithms.policy_aggregator import PolicyAggregator

    game = exact_model("openspiel/kuhn_poker")
    form = sequence_form(game)
    rng = np.random.default_rng(7)
    members = [[_random_table(form, p, rng, pure_fraction=0.5) for _ in range(4)] for p in range(2)]
    weights = [rng.dirichlet(np.ones(4)) for _ in range(2)]

    def as_openspiel(table):
        policy = openspiel_policy.TabularPolicy(game)
        for key, index in policy.state_lookup.items():
            if key in table:
                policy.action_probability_array[index] = table[key]
        return policy

    python_policies = [[as_openspiel(t) for t in members[p]] for p in range(2)]
    aggregated = PolicyAggregator(game).aggregate([0, 1], python_policies, [list(w) for w in weights])
    checked = 0
    for player in range(2):
        plans = form.realization_plans(player, members[player])
        mixed = mix_tables(form, player, plans, weights[player])
        reference = aggregated.policy[player]
        for key in form.keys[player]:
            expected = np.zeros(form.num_actions)
            for action, probability in reference[key].items():
                expected[action] = probability
            np.testing.assert_allclose(mixed[key], expected, atol=1e-10, err_msg=key)
            checked += 1
        if player == 0:
            # Averaging action probabilities is NOT the mixture where a member's own earlier
            # action leads to the state (player 0's second decision; player 1 has none): the
            # test would catch it.
            naive = {key: np.average([m[key] for m in members[0]], axis=0, weights=weights[0]) for key in form.keys[0]}
            assert max(np.abs(naive[k] - np.asarray(mixed[k])).max() for k in form.keys[0]) > 0.01
    assert checked == 12


def test_mixture_is_realization_equivalent_on_leduc():
    game = exact_model("openspiel/leduc_poker")
    form = sequence_form(game)
    rng = np.random.default_rng(3)
    members = [[_random_table(form, p, rng, pure_fraction=0.3) for _ in range(3)] for p in range(2)]
    weights = [np.array([0.5, 0.3, 0.2]), np.array([0.1, 0.6, 0.3])]
    mixed = [mix_tables(form, p, form.realization_plans(p, members[p]), weights[p]) for p in range(2)]
    # Against any fixed opponent, the mixture earns exactly the weighted average of its members.
    block = payoff_block_job({"game": "openspiel/leduc_poker", "policies": [members[0] + [mixed[0]], members[1]]})
    np.testing.assert_allclose(block[:, 3, :], np.tensordot(weights[0], block[:, :3, :], axes=([0], [1])), atol=1e-12)


# --- exact payoffs and exploitability -----------------------------------------------------------------


@pytest.mark.parametrize("game_id", ["openspiel/kuhn_poker", "openspiel/leduc_poker", "openspiel/kuhn_poker?players=3"])
def test_sequence_form_payoffs_equal_pyspiel_expected_returns(game_id):
    game = exact_model(game_id)
    form = sequence_form(game)
    rng = np.random.default_rng(11)
    tables = [[_random_table(form, p, rng, pure_fraction=0.2) for _ in range(2)] for p in range(form.num_players)]
    block = payoff_block_job({"game": game_id, "policies": tables})
    for index in np.ndindex(*(2,) * form.num_players):
        joint = {}
        for player, member in enumerate(index):
            joint.update(tables[player][member])
        policy = _pyspiel_policy(joint, form)  # bound: pyspiel keeps a raw pointer to it
        expected = pyspiel.expected_returns(game.new_initial_state(), policy, -1, True)
        np.testing.assert_allclose(block[(slice(None), *index)], expected, atol=1e-12)


def _pyspiel_policy(table: dict, form) -> pyspiel.TabularPolicy:
    entries = {}
    for player in range(form.num_players):
        for key, legal in zip(form.keys[player], form.legal_actions[player]):
            entries[key] = [(a, float(table[key][a])) for a in legal]
    return pyspiel.TabularPolicy(entries)


@pytest.mark.parametrize("game_id", ["openspiel/kuhn_poker", "openspiel/leduc_poker"])
def test_exploitability_job_equals_games_extensive(game_id):
    from games.extensive import exploitability

    game = exact_model(game_id)
    form = sequence_form(game)
    rng = np.random.default_rng(5)
    tables = [_random_table(form, p, rng, pure_fraction=0.3) for p in range(2)]
    ours = exploitability_job({"game": game_id, "policies": tables})
    joint = {**tables[0], **tables[1]}
    reference = exploitability(game, joint)
    assert ours["nash_conv"] == pytest.approx(reference.nash_conv, abs=1e-12)
    np.testing.assert_allclose(ours["best_response_values"], reference.best_response_values, atol=1e-12)
    np.testing.assert_allclose(ours["values"], reference.values, atol=1e-12)


def test_normal_form_payoff_block_contracts_every_seat():
    payoffs = exact_model("matrix/battle_of_sexes").payoffs
    rows = [[1.0, 0.0], [0.25, 0.75]]
    columns = [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    block = payoff_block_job({"game": "matrix/battle_of_sexes", "policies": [rows, columns]})
    assert block.shape == (2, 2, 3)
    for i, x in enumerate(rows):
        for j, y in enumerate(columns):
            expected = [np.asarray(x) @ payoffs[p] @ np.asarray(y) for p in range(2)]
            np.testing.assert_allclose(block[:, i, j], expected, atol=1e-15)


def test_new_blocks_cover_each_new_entry_once():
    old, new = (2, 1, 3), (4, 3, 3)
    covered = np.zeros(new, dtype=int)
    for block in new_blocks(old, new):
        covered[np.ix_(*[list(r) for r in block])] += 1
    expected = np.ones(new, dtype=int)
    expected[: old[0], : old[1], : old[2]] = 0
    np.testing.assert_array_equal(covered, expected)


def test_payoff_table_grows_and_merges_samples():
    table = PayoffTable(2, (1, 1))
    table.set_exact([[0], [0]], [[[0.5]], [[-0.5]]])
    table.grow((2, 1))
    assert not table.is_complete()
    rng = np.random.default_rng(0)
    returns = rng.normal(size=(400, 2))
    table.add_samples((1, 0), returns[:150])
    table.add_samples((1, 0), returns[150:])
    np.testing.assert_allclose(table.mean[:, 1, 0], returns.mean(axis=0), atol=1e-12)
    half = 1.959963984540054 * returns.std(axis=0, ddof=1) / np.sqrt(400)
    np.testing.assert_allclose(table.half_width[:, 1, 0], half, rtol=1e-10)
    assert table.count[1, 0] == 400 and table.half_width[0, 0, 0] == 0.0 and table.exact[0, 0]
    with pytest.raises(LeagueError):
        table.add_samples((0, 0), returns[:3])  # exact entries take no samples


# --- meta-solvers -------------------------------------------------------------------------------------


def test_meta_solvers_on_rock_paper_scissors_members():
    rps = np.asarray(exact_model("matrix/rps").payoffs)  # members = the three pure strategies
    copies = [np.array([3.0, 1.0, 1.0])]
    config = config_from_dict({"prd": {"iterations": 3000}})
    uniform = solve_meta_game("uniform", rps, copies, True, config)[0]
    np.testing.assert_allclose(uniform, [0.6, 0.2, 0.2])  # fictitious play's counts
    for name in ("nash", "alpharank", "prd"):
        weights = solve_meta_game(name, rps, copies, True, config)[0]
        np.testing.assert_allclose(weights, [1 / 3] * 3, atol=1e-3, err_msg=name)
    row, column = solve_meta_game("nash", np.asarray(exact_model("matrix/matching_pennies").payoffs), [np.ones(2)] * 2,
                                  False, config)
    np.testing.assert_allclose(row, [0.5, 0.5], atol=1e-9)
    np.testing.assert_allclose(column, [0.5, 0.5], atol=1e-9)


def test_alpharank_meta_solver_on_prisoners_dilemma_picks_defect():
    payoffs = np.asarray(exact_model("matrix/prisoners_dilemma").payoffs)
    config = config_from_dict({})
    shared = solve_meta_game("alpharank", payoffs, [np.ones(2)], True, config)[0]
    assert shared[1] > 0.99  # defect dominates
    row, column = solve_meta_game("alpharank", payoffs, [np.ones(2)] * 2, False, config)
    assert row[1] > 0.99 and column[1] > 0.99


@needs_gambit
def test_general_sum_nash_meta_game_in_a_league():
    config = config_from_dict(
        {"league": {"game": "matrix/battle_of_sexes", "populations": "per_seat", "initial_policy": "uniform",
                    "generations": 3}}
    )
    league = League.create(config).run()
    assert league.history[-1]["nash_conv"] <= 1e-9


def test_three_player_kuhn_with_replicator_dynamics():
    config = config_from_dict(
        {"league": {"game": "openspiel/kuhn_poker?players=3", "meta_solver": "prd", "generations": 3},
         "prd": {"iterations": 300}}
    )
    league = League.create(config).run()
    assert league.payoffs.values().shape[0] == 3 and league.payoffs.is_complete()
    assert league.history[-1]["nash_conv"] < 0.6 * league.history[0]["nash_conv"]
    with pytest.raises(LeagueError, match="two-player"):
        League.create(with_overrides(config, {"league.meta_solver": "nash"}))


def test_shared_population_needs_a_symmetric_game():
    config = config_from_dict({"league": {"game": "openspiel/kuhn_poker", "populations": "shared"}})
    with pytest.raises(LeagueError, match="symmetric"):
        League.create(config)


def test_meta_solvers_and_oracles_are_registries_the_config_lists():
    from league import config as league_config

    assert tuple(META_SOLVERS) == league_config.META_SOLVERS == ("nash", "uniform", "alpharank", "prd")
    assert tuple(ORACLES) == league_config.ORACLES == ("exact_br", "rl_br", "rllib_ppo", "search_br")
    config = config_from_dict({})
    with pytest.raises(LeagueError, match=r"unknown meta-solver 'nsh' \(choose from nash, uniform, alpharank, prd\)"):
        solve_meta_game("nsh", np.zeros((2, 1, 1)), [np.ones(1)] * 2, False, config)
    with pytest.raises(LeagueError, match=r"unknown oracle 'exact' \(choose from exact_br, rl_br, rllib_ppo, search_br\)"):
        make_oracle("exact", config)
    with pytest.raises(LeagueError, match="registered twice"):
        meta_solver("nash")(lambda *args: [])
    assert [type(make_oracle(name, config)).__name__ for name in ORACLES] == [
        "ExactBestResponse", "RLBestResponse", "RLlibPPOOracle", "SearchBestResponse"]


# --- backends ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "game_id, backend, record",
    [
        ("matrix/rps", NormalFormBackend, StrategyPolicy),
        ("markov/soccer?start_ball=A", MarkovBackend, MarkovPolicy),
        ("openspiel/kuhn_poker", OpenSpielBackend, TabularPolicy),
    ],
)
def test_each_exact_model_has_its_backend_and_policy_record(game_id, backend, record):
    game = make_backend(game_id)
    assert type(game) is backend and BACKENDS[game.kind] is backend
    policy = game.initial_policy(0, "uniform", np.random.default_rng(0))
    assert type(policy) is record
    game.check_policy(0, policy, "the initial member")
    # A record of another game's kind is refused, as a loaded member of the wrong game would be.
    other = TabularPolicy({"0": [0.5, 0.5]}) if record is not TabularPolicy else StrategyPolicy([0.5, 0.5])
    with pytest.raises(LeagueError, match="the foreign member"):
        game.check_policy(0, other, "the foreign member")
    # Job data is the record's plain data, and an answer in job data becomes the same record again.
    assert game.member_policy(game.job_policy(policy)) == policy
    assert game.symmetric() is (game_id == "matrix/rps")
    assert (game.payoff_tensor() is not None) is (backend is NormalFormBackend)


def test_a_game_without_an_exact_model_has_no_backend():
    with pytest.raises(LeagueError, match="exact model"):
        make_backend("mpe/simple_spread")


def test_every_job_is_picklable_and_goes_through_the_executor(pickling_executor):
    config = config_from_dict({"league": {"game": "openspiel/kuhn_poker", "generations": 3}})
    executor = pickling_executor
    league = League.create(config, executor=executor).run()
    reference = League.create(config).run()
    assert [e["exploitability"] for e in league.history] == [e["exploitability"] for e in reference.history]
    assert executor.calls["exact_best_response_job"] == 2 * 3
    assert executor.calls["exploitability_job"] == 4
    assert executor.calls["payoff_block_job"] >= 4


def test_initial_random_policy_uses_the_league_seed():
    def first_member(seed):
        config = config_from_dict(
            {"league": {"game": "openspiel/kuhn_poker", "initial_policy": "random", "generations": 0, "seed": seed}}
        )
        return League.create(config).populations[0][0].policy

    assert first_member(1) == first_member(1)
    assert any(first_member(1) != first_member(s) for s in (2, 3, 4))
    game = make_backend("openspiel/kuhn_poker")
    assert all(sorted(row) == [0.0, 1.0] for row in first_member(1).table.values())
    assert set(first_member(1).table) == set(game.form.keys[0])


def test_a_one_player_game_is_refused_with_the_command_that_solves_it():
    # gym/FrozenLake-v1 has an exact model (games.mdp), but a league needs at least two seats.
    with pytest.raises(LeagueError, match=r"^league.game: 'gym/FrozenLake-v1' has 1 player; a league needs at least 2 "
                                          r"\(for a one-player game's optimal policy: marl eval mdp\)$"):
        config_from_dict({"league": {"game": "gym/FrozenLake-v1"}})


# --- sampled payoffs -----------------------------------------------------------------------------

def _sampled_kuhn(schedule: str = "bandit", generations: int = 3):
    return config_from_dict({"league": {"game": "openspiel/kuhn_poker", "generations": generations},
                             "payoffs": {"method": "sampled", "schedule": schedule, "epsilon": 0.2}})


def test_a_sampled_payoff_league_estimates_every_matchup_and_stops_at_the_bound():
    league = League.create(_sampled_kuhn()).run()
    table = league.payoffs
    assert not table.exact.any() and table.count.min() >= 10
    exact = League.create(config_from_dict({"league": {"game": "openspiel/kuhn_poker", "generations": 3}})).run()
    # Here the sampled meta-strategies lead to the same members as the exact league's, so the two tables
    # measure the same matchups: every estimate lies within 3 half-widths of the exact value.
    assert [[m.policy.table for m in p] for p in league.populations] == \
        [[m.policy.table for m in p] for p in exact.populations]
    assert np.all(np.abs(table.mean[0] - exact.payoffs.mean[0]) <= 3 * table.half_width[0] + 1e-9)
    for entry in league.history:
        sampling = entry["payoff_sampling"]
        assert sampling["bound_reached"] and sampling["bound"] <= 0.2 and sampling["episodes"] > 0
    assert league.history[-1]["payoff_sampling"]["total_episodes"] == int(table.count.sum())
    assert league.history[-1]["exploitability"] < league.history[0]["exploitability"]


def test_a_resumed_sampled_league_ends_as_an_uninterrupted_one(tmp_path):
    whole = League.create(_sampled_kuhn(generations=3), tmp_path / "whole").run()
    part = League.create(_sampled_kuhn(generations=3), tmp_path / "part")
    part.step()
    resumed = League.load(tmp_path / "part").run()
    np.testing.assert_array_equal(resumed.payoffs.count, whole.payoffs.count)
    np.testing.assert_allclose(resumed.payoffs.mean, whole.payoffs.mean)
    assert [h["exploitability"] for h in resumed.history] == [h["exploitability"] for h in whole.history]


@pytest.mark.parametrize("league, message", [
    ({"game": "matrix/rps"}, "two-player zero-sum OpenSpiel"),
    ({"game": "openspiel/kuhn_poker", "meta_solver": "alpharank"}, "nash meta-solver"),
])
def test_sampled_payoffs_are_refused_where_the_bound_does_not_apply(league, message):
    with pytest.raises(LeagueError, match=message):
        config_from_dict({"league": league, "payoffs": {"method": "sampled"}})
