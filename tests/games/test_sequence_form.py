"""The sequence form and its LP: exact equilibria of Kuhn and Leduc poker, the matrices, the policy file, the refusals."""

from __future__ import annotations

import json

import numpy as np
import pyspiel
import pytest

from games import extensive, sequence_form
from games.errors import GameError, SolverError


def _random_table(game: pyspiel.Game, seed: int) -> dict[str, np.ndarray]:
    """A seeded random behavioural policy over every information state of both players."""
    rng = np.random.default_rng(seed)
    table = {}
    for key, row in extensive.uniform_table(game).items():
        weights = rng.random(len(row)) * (row > 0)
        table[key] = weights / weights.sum()
    return table


def test_kuhn_value_is_minus_one_eighteenth_and_the_equilibrium_is_exact(kuhn):
    """Kuhn poker's value for the first player is -1/18; the LP's profile is unexploitable to 1e-9."""
    solution = sequence_form.solve_lp(kuhn)
    assert abs(solution.value - (-1.0 / 18.0)) <= 1e-9
    result = extensive.exploitability(kuhn, solution.table)
    assert result.exploitability <= 1e-9
    # The profile's own value is the game's value, as an equilibrium's must be.
    assert abs(result.values[0] - (-1.0 / 18.0)) <= 1e-9 and abs(result.values[1] - 1.0 / 18.0) <= 1e-9
    assert solution.num_sequences == (13, 13)  # the empty sequence and 6 information states x 2 actions
    assert len(solution.table) == 12


def test_leduc_equilibrium_is_exploitable_by_less_than_1e_8(leduc):
    """Leduc poker: the LP's profile has exploitability <= 1e-8 and its value is the LP's value."""
    solution = sequence_form.solve_lp(leduc)
    result = extensive.exploitability(leduc, solution.table)
    assert result.exploitability <= 1e-8
    assert abs(result.values[0] - solution.value) <= 1e-8
    # Leduc's value for the first player (Southey et al. 2005 report -0.0856).
    assert -0.0857 < solution.value < -0.0855
    assert len(solution.table) == 936


def test_the_plans_satisfy_the_constraints_and_give_back_the_table(kuhn):
    """E x = e and F y = f hold for the LP's plans, and the behavioural table's plans are those plans."""
    solution = sequence_form.solve_lp(kuhn)
    form = sequence_form.sequence_form(kuhn)
    for player, plan in enumerate(solution.plans):
        constraints = form.constraint_matrix(player)
        target = np.zeros(constraints.shape[0])
        target[0] = 1.0
        assert np.abs(constraints @ plan - target).max() <= 1e-12
        assert plan.min() >= -1e-12
        again = form.realization_plans(player, [solution.table])[0]
        assert np.abs(again - plan).max() <= 1e-12


def test_payoff_matrix_gives_the_values_of_the_sequence_form(leduc):
    """x^T A_p y equals `values` (and pyspiel's expected returns) for random policies; E x = e for their plans."""
    form = sequence_form.sequence_form(leduc)
    first, second = _random_table(leduc, 1), _random_table(leduc, 2)
    x = form.realization_plans(0, [first])[0]
    y = form.realization_plans(1, [second])[0]
    values = form.values([x[None], y[None]]).reshape(2)
    for player in range(2):
        assert x @ (form.payoff_matrix(player) @ y) == pytest.approx(values[player], abs=1e-12)
    profile = {**{k: first[k] for k in form.keys[0]}, **{k: second[k] for k in form.keys[1]}}
    policy = extensive.to_pyspiel_policy(leduc, profile)
    expected = pyspiel.expected_returns(leduc.new_initial_state(), policy, -1, True)
    assert np.allclose(values, expected, atol=1e-12)
    for player, plan in ((0, x), (1, y)):
        constraints = form.constraint_matrix(player)
        assert constraints.shape == (1 + len(form.keys[player]), form.num_sequences[player])
        assert np.abs(constraints @ plan - np.eye(1, constraints.shape[0])[0]).max() <= 1e-12


def test_behaviour_table_is_uniform_where_the_plan_does_not_reach(kuhn):
    """A plan that always bets first never reaches "pass, then bet": its behaviour there is uniform, elsewhere the policy's."""
    form = sequence_form.sequence_form(kuhn)
    table = extensive.uniform_table(kuhn)
    # Player 0's keys are its card ("0") and its card after pass-bet ("0pb"); always bet at the first.
    for key in form.keys[0]:
        table[key] = np.array([0.0, 1.0]) if len(key) == 1 else np.array([1.0, 0.0])
    plan = form.realization_plans(0, [table])[0]
    behaviour = form.behaviour_table(0, plan)
    assert sorted(len(key) for key in form.keys[0]) == [1, 1, 1, 3, 3, 3]
    for key in form.keys[0]:
        expected = [0.0, 1.0] if len(key) == 1 else [0.5, 0.5]
        assert np.array_equal(behaviour[key], expected), key


def test_solve_to_file_writes_the_cfr_policy_format(kuhn, tmp_path):
    """`solve_to_file(..., "sequence-form-lp")` writes a marl.tabular_policy/1 file whose exploitability is the summary's."""
    out = tmp_path / "kuhn_lp.json"
    summary = extensive.solve_to_file(kuhn, "sequence-form-lp", 100, out)
    assert summary["method"] == "sequence-form-lp" and summary["out"] == str(out)
    assert abs(summary["game_value"] - (-1.0 / 18.0)) <= 1e-9
    assert summary["exploitability"] <= 1e-9
    assert summary["nash_conv"] == pytest.approx(2 * summary["exploitability"], abs=1e-15)
    assert summary["num_sequences"] == [13, 13]
    assert "iterations" not in summary and "seed" not in summary
    assert json.loads(out.read_text())["format"] == extensive.POLICY_FORMAT
    assert extensive.exploitability_from_file(kuhn, out).exploitability == pytest.approx(summary["exploitability"], abs=1e-15)
    table = extensive.solve(kuhn, "sequence-form-lp")
    assert extensive.exploitability(kuhn, table).exploitability <= 1e-9
    assert "sequence-form-lp" in extensive.SOLVER_METHODS


@pytest.mark.parametrize(
    "name, message",
    [
        ("kuhn_poker(players=3)", "two-player"),
        ("goofspiel(num_cards=3)", "turn-based"),
        ("sheriff", "zero-sum"),
    ],
)
def test_games_it_does_not_apply_to_are_refused(name, message, tmp_path):
    """Three players, simultaneous moves, general-sum: a SequenceFormError (a SolverError), no file written."""
    game = pyspiel.load_game(name)
    out = tmp_path / "never.json"
    with pytest.raises(sequence_form.SequenceFormError, match=message):
        extensive.solve_to_file(game, "sequence-form-lp", 1, out)
    assert not out.exists()
    assert issubclass(sequence_form.SequenceFormError, SolverError) and issubclass(sequence_form.SequenceFormError, GameError)


def test_the_builder_refuses_simultaneous_moves():
    """The tree walk itself refuses a simultaneous-move game with a SequenceFormError."""
    with pytest.raises(sequence_form.SequenceFormError, match="simultaneous moves"):
        sequence_form.build_sequence_form(pyspiel.load_game("goofspiel(num_cards=3)"))
