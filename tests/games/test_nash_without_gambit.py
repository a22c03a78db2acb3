"""Without pygambit (the optional gambit extra) the Gambit methods name the extra and auto falls back to the LP."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from games.errors import SolverError
from games.nash import gambit_available, solve_nash
from games.normal_form import NormalFormGame, matrix_game

GAMBIT_METHODS = ("enumerate", "lemke-howson", "simplicial", "gnm", "logit")


@pytest.fixture
def no_gambit(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygambit", None)  # `import pygambit` now raises ImportError


@pytest.mark.parametrize("method", GAMBIT_METHODS)
def test_gambit_methods_raise_one_line_naming_the_extra(no_gambit: None, method: str) -> None:
    assert not gambit_available()
    with pytest.raises(SolverError) as caught:
        solve_nash(matrix_game("battle_of_sexes"), method)
    message = str(caught.value)
    assert "\n" not in message
    assert message == f"Nash method {method!r} runs Gambit, which is not installed; it is an optional extra: pip install 'marl[gambit]'"


def test_auto_solves_zero_sum_games_by_the_lp_without_gambit(no_gambit: None) -> None:
    result = solve_nash(matrix_game("biased_rps"))
    assert result.method == "lp" and not result.complete
    # biased RPS (OpenSpiel's matrix_brps): the unique equilibrium is (1/16, 10/16, 5/16) for both players
    for strategy in result.equilibria[0].strategies:
        np.testing.assert_allclose(strategy, [1 / 16, 10 / 16, 5 / 16], atol=1e-9)
    every = solve_nash(matrix_game("rps"), all_equilibria=True)
    assert every.method == "lp" and not every.complete and "needs Gambit" in every.note
    np.testing.assert_allclose(every.equilibria[0].strategies[0], [1 / 3] * 3, atol=1e-9)


def test_auto_on_general_sum_games_names_the_extra_without_gambit(no_gambit: None) -> None:
    with pytest.raises(SolverError, match=r"general-sum game 'battle_of_sexes' needs Gambit.*marl\[gambit\]"):
        solve_nash(matrix_game("battle_of_sexes"))
    with pytest.raises(SolverError, match=r"3-player game .* needs Gambit"):
        solve_nash(NormalFormGame(np.zeros((3, 2, 2, 2))))
    # the methods that need no Gambit still answer general-sum games: defect/defect, payoff 1 each
    pure = solve_nash(matrix_game("prisoners_dilemma"), "pure")
    assert [e.payoffs for e in pure.equilibria] == [[1.0, 1.0]]


def test_lemke_howson_checks_the_player_count_before_needing_gambit(no_gambit: None) -> None:
    with pytest.raises(SolverError, match="lemke-howson applies to two-player games"):
        solve_nash(NormalFormGame(np.zeros((3, 2, 2, 2))), "lemke-howson")
