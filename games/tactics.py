"""One-move tactics read from a game's observation vector: which legal moves win at once.

A policy that only sees observations (as every policy the collector drives) cannot clone an
OpenSpiel state to look one move ahead, so for the games listed in `WINNING_MOVES` the board is
read back from the observation `games.openspiel_env.observation_vector` gives. OpenSpiel ships
no such helper (its bots search on states), hence this module.

``openspiel/connect_four``: OpenSpiel's observation tensor, 3 planes of 6 × 7 cells (player 0's
pieces, player 1's pieces, empty), row 0 the bottom row. The player to move is the one with
fewer pieces (player 0 on a tie), so the reading also holds for a board whose two piece planes
were exchanged (`league.selfplay` ``perspective_swap: [0, 42, 42]``): it then names the mover's
plane the same way.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from games.errors import GameError

__all__ = ["WINNING_MOVES", "connect_four_winning_moves", "winning_moves"]

ROWS, COLUMNS = 6, 7
_LINES = ((0, 1), (1, 0), (1, 1), (1, -1))  # (row, column) steps: horizontal, vertical, two diagonals


def _completes_four(pieces: np.ndarray, row: int, column: int) -> bool:
    """Whether a piece at (row, column) joins `pieces` (a 6 × 7 bool board) into four in a line."""
    for dr, dc in _LINES:
        count = 1
        for sign in (1, -1):
            r, c = row + sign * dr, column + sign * dc
            while 0 <= r < ROWS and 0 <= c < COLUMNS and pieces[r, c]:
                count += 1
                r, c = r + sign * dr, c + sign * dc
        if count >= 4:
            return True
    return False


def connect_four_winning_moves(obs: np.ndarray) -> np.ndarray:
    """`[B, 7]` bool: the columns where the player to move wins at once, for observations `[B, ≥ 84]`.

    Features past the two piece planes (the empty plane, an appended agent id) are not read.
    """
    obs = np.asarray(obs)
    if obs.ndim != 2 or obs.shape[1] < 2 * ROWS * COLUMNS:
        raise GameError(f"connect four observations must be [batch, >= 84] (two 6x7 piece planes first), got {obs.shape}")
    planes = obs[:, : 2 * ROWS * COLUMNS].reshape(len(obs), 2, ROWS, COLUMNS) > 0.5
    out = np.zeros((len(obs), COLUMNS), dtype=bool)
    for b, (first, second) in enumerate(planes):
        mine = first if first.sum() <= second.sum() else second
        filled = first | second
        for column in range(COLUMNS):
            empty = np.flatnonzero(~filled[:, column])
            if len(empty) and _completes_four(mine, int(empty[0]), column):
                out[b, column] = True
    return out


WINNING_MOVES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "openspiel/connect_four": connect_four_winning_moves,
}


def winning_moves(game_id: str) -> Callable[[np.ndarray], np.ndarray]:
    """The immediate-win reader of a game (`WINNING_MOVES`); GameError for a game without one."""
    try:
        return WINNING_MOVES[game_id]
    except KeyError:
        raise GameError(f"no one-move tactics for {game_id!r}; games with them: {sorted(WINNING_MOVES)}") from None
