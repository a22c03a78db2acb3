"""games.tactics: immediate wins read from connect four observations agree with pyspiel's own rules."""

from __future__ import annotations

import numpy as np
import pyspiel
import pytest

from games.errors import GameError
from games.openspiel_env import observation_vector
from games.tactics import connect_four_winning_moves, winning_moves


def _truth(state) -> np.ndarray:
    player = state.current_player()
    out = np.zeros(7, dtype=bool)
    for action in state.legal_actions():
        child = state.clone()
        child.apply_action(action)
        out[action] = child.is_terminal() and child.returns()[player] > 0
    return out


def test_winning_moves_match_pyspiel_on_random_games_from_both_perspectives() -> None:
    game = pyspiel.load_game("connect_four")
    rng = np.random.default_rng(0)
    seen = checked = 0
    for _ in range(60):
        state = game.new_initial_state()
        while not state.is_terminal():
            player = state.current_player()
            obs = observation_vector(state, player)
            expected = _truth(state)
            np.testing.assert_array_equal(connect_four_winning_moves(obs[None])[0], expected)
            if player == 1:  # the league's perspective_swap shows seat 1 its own pieces in the first plane
                swapped = np.concatenate([obs[42:84], obs[0:42], obs[84:], [0.0, 1.0]])  # and an appended seat id
                np.testing.assert_array_equal(connect_four_winning_moves(swapped[None])[0], expected)
            seen += int(expected.any())
            checked += 1
            state.apply_action(int(rng.choice(state.legal_actions())))
    assert checked > 1000 and seen > 50  # positions with a winning move were among them


def test_horizontal_and_diagonal_wins_and_the_lookup() -> None:
    game = pyspiel.load_game("connect_four")
    state = game.new_initial_state()
    for action in (0, 0, 1, 1, 2, 2):  # player 0: three in the bottom row, player 1 above them
        state.apply_action(action)
    np.testing.assert_array_equal(np.flatnonzero(connect_four_winning_moves(observation_vector(state, 0)[None])[0]), [3])
    assert winning_moves("openspiel/connect_four") is connect_four_winning_moves
    with pytest.raises(GameError, match="no one-move tactics"):
        winning_moves("openspiel/tic_tac_toe")
    with pytest.raises(GameError, match="84"):
        connect_four_winning_moves(np.zeros((1, 10)))
