"""Tabular Markov games: Littman's soccer, Hu & Wellman's grid game 1, and the catalogue of both.

The model, `MarkovGame` (the tuple (N, S, A, P, R, gamma) of seed A13.259, its checks, its JSON
format) and its environment `MarkovGameEnv` live in `games.markov_model`; both are re-exported
here, so ``from games.markov import MarkovGame`` keeps working. This module holds the games built
on the model: `soccer`, `grid_game`, and `markov_game(name)` over `MARKOV_GAMES`.
"""

from __future__ import annotations

import functools
import numbers
from collections.abc import Sequence

import numpy as np

from games.errors import GameOptionError, UnknownGameError
from games.markov_model import MarkovGame, MarkovGameEnv

__all__ = [
    "GRID_ACTIONS",
    "MARKOV_GAMES",
    "SOCCER_ACTIONS",
    "MarkovGame",
    "MarkovGameEnv",
    "grid_game",
    "markov_game",
    "soccer",
]


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def _two_player_game(
    name: str,
    arrays: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    gamma: float,
    players: list[str],
    state_names: list[str],
    actions: Sequence[str],
) -> MarkovGame:
    """A two-player `MarkovGame` from (P, R, initial, terminal), both players with the same actions."""
    transitions, rewards, initial, terminal = arrays
    return MarkovGame(
        transitions,
        rewards,
        gamma=gamma,
        initial=initial,
        terminal=terminal,
        players=players,
        state_names=state_names,
        action_names=[list(actions), list(actions)],
        name=name,
    )


# --- Littman's soccer ----------------------------------------------------------------------------

SOCCER_ROWS, SOCCER_COLS = 4, 5
SOCCER_GOAL_ROWS = (1, 2)
SOCCER_ACTIONS = ["N", "S", "E", "W", "stand"]
_SOCCER_MOVES = [(-1, 0), (1, 0), (0, 1), (0, -1), (0, 0)]
SOCCER_START = {"A": (1, 3), "B": (2, 1)}


def _soccer_name(pos_a: tuple[int, int], pos_b: tuple[int, int], ball: int) -> str:
    return f"A({pos_a[0]},{pos_a[1]}) B({pos_b[0]},{pos_b[1]}) ball:{'AB'[ball]}"


def _soccer_move(
    positions: list[tuple[int, int]], holder: int, mover: int, action: int
) -> tuple[int, int | None]:
    """Apply one player's move in place -> (ball holder, scorer or None) (Littman's rules)."""
    other = 1 - mover
    (r, c), (dr, dc) = positions[mover], _SOCCER_MOVES[action]
    target = (r + dr, c + dc)
    if target == positions[other]:
        # Littman: the move does not take place and the stationary player gets the ball.
        return (other if holder == mover else holder), None
    if 0 <= target[0] < SOCCER_ROWS and 0 <= target[1] < SOCCER_COLS:
        positions[mover] = target
        return holder, None
    if holder == mover and r in SOCCER_GOAL_ROWS and target[1] in (-1, SOCCER_COLS):
        # Carrying the ball through the left edge scores for A, the right edge for B, whoever carries
        # it (an own goal counts for the opponent).
        return holder, (0 if target[1] == -1 else 1)
    return holder, None  # off the grid elsewhere: the move does not take place


@functools.lru_cache(maxsize=4)
def _soccer_arrays(draw_probability: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    cells = [(r, c) for r in range(SOCCER_ROWS) for c in range(SOCCER_COLS)]
    layouts = [(a, b, ball) for a in cells for b in cells if a != b for ball in (0, 1)]
    index = {layout: i for i, layout in enumerate(layouts)}
    goal_a, goal_b, draw = len(layouts), len(layouts) + 1, len(layouts) + 2
    S = len(layouts) + 3
    n = len(SOCCER_ACTIONS)
    P = np.zeros((S, n, n, S))
    R = np.zeros((2, S, n, n))
    for s, (pos_a, pos_b, ball) in enumerate(layouts):
        for a_a in range(n):
            for a_b in range(n):
                for order in ((0, 1), (1, 0)):  # the two move orders, each with probability 1/2
                    positions = [pos_a, pos_b]
                    holder, scorer = ball, None
                    for mover in order:
                        holder, scorer = _soccer_move(positions, holder, mover, (a_a, a_b)[mover])
                        if scorer is not None:
                            break
                    if scorer is None:
                        nxt = index[(positions[0], positions[1], holder)]
                        P[s, a_a, a_b, nxt] += 0.5 * (1.0 - draw_probability)
                        P[s, a_a, a_b, draw] += 0.5 * draw_probability
                    else:
                        P[s, a_a, a_b, goal_a if scorer == 0 else goal_b] += 0.5
                        sign = 1.0 if scorer == 0 else -1.0
                        R[0, s, a_a, a_b] += 0.5 * sign
                        R[1, s, a_a, a_b] -= 0.5 * sign
    for s in (goal_a, goal_b, draw):
        P[s, :, :, s] = 1.0
    terminal = np.zeros(S, dtype=bool)
    terminal[[goal_a, goal_b, draw]] = True
    initial = np.zeros(S)
    for ball in (0, 1):  # possession at the start is random
        initial[index[(SOCCER_START["A"], SOCCER_START["B"], ball)]] = 0.5
    names = [_soccer_name(*layout) for layout in layouts] + ["goal A", "goal B", "draw"]
    return _read_only(P), _read_only(R), _read_only(initial), _read_only(terminal), names


def soccer(draw_probability: float = 0.1, gamma: float = 0.9, start_ball: str = "random") -> MarkovGame:
    """Littman's (1994) two-player zero-sum soccer ("Markov games as a framework for multi-agent RL").

    A 4x5 grid (cells (row, column), row 0 at the top); players "A" and "B"; actions N, S, E, W,
    stand. The two moves are executed in random order (each order with probability 1/2). A player
    moving into the other's square does not move, and if it had the ball the stationary player gets
    it. The goals are the off-grid edges of the middle two rows (rows 1 and 2): carrying the ball off
    the left edge scores for A, off the right edge for B (so carrying it into one's own goal scores for
    the opponent); other moves off the grid do not take place. A goal pays +1 to the scorer and -1 to
    the other and ends the game ("goal A" / "goal B"). Otherwise the game is declared a draw with
    probability `draw_probability` after each step (Littman's 0.1), reward 0 ("draw").

    Start (Littman's Figure 1): A at (1, 3) on the right, B at (2, 1) on the left, the ball with
    either player with probability 1/2 (``start_ball="random"``), or with "A" or "B" for certain (a
    start whose Shapley value is not 0 by symmetry: +-0.1315 at gamma 0.9). States are (A's cell, B's cell, who has the ball) with
    distinct cells, named like "A(1,3) B(2,1) ball:A", plus the three terminal states: 763 in all.
    Rewards are expectations over the move order (an order-dependent goal pays +-1/2).
    """
    if isinstance(draw_probability, bool) or not isinstance(draw_probability, numbers.Real):
        raise GameOptionError(f"draw_probability must be a number in [0, 1), got {draw_probability!r}")
    if not 0.0 <= float(draw_probability) < 1.0:
        raise GameOptionError(f"draw_probability must be in [0, 1), got {draw_probability}")
    if start_ball not in ("random", "A", "B"):
        raise GameOptionError(f"start_ball must be 'random', 'A' or 'B', got {start_ball!r}")
    P, R, initial, terminal, names = _soccer_arrays(float(draw_probability))
    if start_ball != "random":
        start = np.flatnonzero(initial)  # the two start states, ball with A then with B
        initial = np.zeros_like(initial)
        initial[start["AB".index(start_ball)]] = 1.0
    return _two_player_game("soccer", (P, R, initial, terminal), gamma, ["A", "B"], names, SOCCER_ACTIONS)


# --- Hu & Wellman's grid game 1 ---------------------------------------------------------------------

GRID_SIZE = 3
GRID_ACTIONS = ["up", "down", "left", "right"]
_GRID_MOVES = [(-1, 0), (1, 0), (0, -1), (0, 1)]
GRID_START = ((2, 0), (2, 2))
GRID_GOALS = ((0, 2), (0, 0))
GRID_GOAL_REWARD = 100.0
GRID_COLLISION_REWARD = -1.0


def _grid_move(cell: tuple[int, int], action: int) -> tuple[int, int]:
    r, c = cell[0] + _GRID_MOVES[action][0], cell[1] + _GRID_MOVES[action][1]
    if 0 <= r < GRID_SIZE and 0 <= c < GRID_SIZE:
        return (r, c)
    return cell  # Hu & Wellman: a move off the grid leaves the player where it is


def grid_game(gamma: float = 0.99) -> MarkovGame:
    """Hu & Wellman's (2003) grid game 1 (Nash Q-learning, JMLR 4), a general-sum two-player game.

    A 3x3 grid (cells (row, column), row 0 at the top). player_0 (their agent 1) starts bottom-left
    (2, 0) with its goal top-right (0, 2); player_1 (agent 2) starts bottom-right (2, 2) with its goal
    top-left (0, 0). Actions up, down, left, right, taken simultaneously; a move off the grid leaves
    the player in place. If both players would end up in the same cell, other than a goal cell, both
    bounce back to their previous cells and each gets -1 (a player bumped off the grid counts as ending
    in its own cell). A player reaching its goal gets +100 and the game ends, when one or both players
    reach their goals: terminal states "goal player_0", "goal player_1" and "goal both".
    Otherwise rewards are 0. States are named like "(2,0) (2,2)": player_0's cell, then player_1's.
    """
    cells = [(r, c) for r in range(GRID_SIZE) for c in range(GRID_SIZE)]
    layouts = [(p, q) for p in cells for q in cells if p != q and p != GRID_GOALS[0] and q != GRID_GOALS[1]]
    index = {layout: i for i, layout in enumerate(layouts)}
    names = [f"({p[0]},{p[1]}) ({q[0]},{q[1]})" for p, q in layouts] + [
        "goal player_0",
        "goal player_1",
        "goal both",
    ]
    win_0, win_1, win_both = len(layouts), len(layouts) + 1, len(layouts) + 2
    S, n = len(names), len(GRID_ACTIONS)
    P = np.zeros((S, n, n, S))
    R = np.zeros((2, S, n, n))
    for s, (p, q) in enumerate(layouts):
        for a0 in range(n):
            for a1 in range(n):
                t0, t1 = _grid_move(p, a0), _grid_move(q, a1)
                if t0 == t1 and t0 not in GRID_GOALS:
                    P[s, a0, a1, s] = 1.0
                    R[:, s, a0, a1] = GRID_COLLISION_REWARD
                    continue
                reached = (t0 == GRID_GOALS[0], t1 == GRID_GOALS[1])
                R[0, s, a0, a1] = GRID_GOAL_REWARD if reached[0] else 0.0
                R[1, s, a0, a1] = GRID_GOAL_REWARD if reached[1] else 0.0
                if all(reached):
                    P[s, a0, a1, win_both] = 1.0
                elif reached[0]:
                    P[s, a0, a1, win_0] = 1.0
                elif reached[1]:
                    P[s, a0, a1, win_1] = 1.0
                else:
                    P[s, a0, a1, index[(t0, t1)]] = 1.0
    terminal = np.zeros(S, dtype=bool)
    terminal[[win_0, win_1, win_both]] = True
    for s in (win_0, win_1, win_both):
        P[s, :, :, s] = 1.0
    initial = np.zeros(S)
    initial[index[GRID_START]] = 1.0
    return _two_player_game(
        "grid_game", (P, R, initial, terminal), gamma, ["player_0", "player_1"], names, GRID_ACTIONS
    )


# --- the catalogue ------------------------------------------------------------------------------------

_BUILDERS = {"soccer": soccer, "grid_game": grid_game}
MARKOV_GAMES: tuple[str, ...] = tuple(_BUILDERS)


def markov_game(name: str) -> MarkovGame:
    """A catalogue Markov game by name, with its paper's defaults (see MARKOV_GAMES)."""
    if name not in _BUILDERS:
        raise UnknownGameError(f"unknown Markov game {name!r}; the Markov games are {', '.join(MARKOV_GAMES)}")
    return _BUILDERS[name]()
