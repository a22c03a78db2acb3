"""Sutton & Barto's (2018) Dyna mazes and the four rooms as one-player `MarkovGame`s, and an env that changes its maze mid-run.

The planning benchmarks of chapter 8 (the model-based loop of A13.208: a learned model, A13.203,
planned in, A13.205): a grid of 6 × 9 cells, four actions (up, down, right, left, the book's
order), deterministic moves; a move off the grid or into a wall leaves the agent where it is.
Every step pays 0 except the one that enters the goal, which pays +1 and ends the episode (the
next one starts at S again); γ = 0.95. Layouts are strings, one per row: ``S`` start, ``G``
goal, ``#`` wall, ``.`` open.

- `dyna_maze` is Example 8.1 (Figure 8.2): S in row 2 of column 0, G in the top-right corner,
  walls in column 2 (rows 1–3), column 5 (row 4) and column 7 (rows 0–2); the shortest path
  takes 14 steps.
- `blocking_maze` is Example 8.2 (Figure 8.4): a wall across row 3 with a gap at the right end
  (the 10-step path); after the change the gap is at the left end (16 steps).
- `shortcut_maze` is Example 8.3 (Figure 8.5): the same wall with its gap at the left end (16
  steps); after the change a second gap opens at the right end (10 steps).
- `four_rooms` is Sutton, Precup & Singh's (1999) options gridworld: four rooms joined by
  hallways, start and goal in opposite corners (20 steps at best); the hierarchy benchmark's task.
- `scaled_layout` enlarges a layout as in Example 8.4 (the same maze at a finer resolution).

Every cell is a state, walls included, named ``"r{row}c{col} {letter}"`` so `games.mdp.grid_layout`
lays values on the grid: state ``row * 9 + col``, the same index in both layouts of a changing
maze. No move enters a wall cell; a wall cell's own moves are those of an open cell, which matters
only when a change builds a wall where the agent stands (it then walks out of it).

Changing mazes (`ChangingMazeEnv`). The change happens after a number of environment steps
counted over the agent's whole life, across episodes (the book's 1000 and 3000), not within one
episode. That count is part of no episode, and marl's collectors checkpoint an environment by
replaying its episode in flight from its reset, so a registered game option could not carry it
across ``marl train --resume``. The registered games are therefore the stationary layouts
(``markov/blocking_maze?layout=changed`` is the maze after the change, each with its exact
model), and a run through the change uses the env wrapper, which counts every `step` of its life
(`reset` does not clear the count) and switches from the first layout to the second after
``change_at`` of them: steps 1 … change_at move in the first layout, later steps in the second.
bench/dyna_maze.py drives it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np

from games.errors import GameOptionError, MarkovGameError
from games.markov_model import MarkovGame, MarkovGameEnv

__all__ = [
    "BLOCKING_MAZE", "BLOCKING_MAZE_CHANGED", "DYNA_MAZE", "FOUR_ROOMS", "FOUR_ROOMS_HALLWAYS", "LAYOUTS",
    "MAZE_ACTIONS", "SHORTCUT_MAZE", "SHORTCUT_MAZE_CHANGED", "ChangingMazeEnv", "blocking_maze", "changing_maze_env",
    "dyna_maze", "four_rooms", "maze_game", "scaled_layout", "shortest_path_length", "shortcut_maze",
]

MAZE_ACTIONS = ("up", "down", "right", "left")
_MOVES = ((-1, 0), (1, 0), (0, 1), (0, -1))  # (row, col) offset of each action

# Example 8.1, Figure 8.2.
DYNA_MAZE = (
    ".......#G",
    "..#....#.",
    "S.#....#.",
    "..#......",
    ".....#...",
    ".........",
)
# Example 8.2, Figure 8.4: the gap at the right end of the wall closes and one opens at the left.
BLOCKING_MAZE = (
    "........G",
    ".........",
    ".........",
    "########.",
    ".........",
    "...S.....",
)
BLOCKING_MAZE_CHANGED = (
    "........G",
    ".........",
    ".........",
    ".########",
    ".........",
    "...S.....",
)
# Example 8.3, Figure 8.5: a second gap opens at the right end of the wall.
SHORTCUT_MAZE = BLOCKING_MAZE_CHANGED
SHORTCUT_MAZE_CHANGED = (
    "........G",
    ".........",
    ".........",
    ".#######.",
    ".........",
    "...S.....",
)
# Sutton, Precup & Singh (1999), Figure 2: four rooms joined by four one-cell hallways, inside a
# wall. Start in the top-left room's corner, goal in the bottom-right room's corner: the shortest
# path takes 20 steps through two hallways.
FOUR_ROOMS = (
    "#############",
    "#S....#.....#",
    "#.....#.....#",
    "#...........#",
    "#.....#.....#",
    "#.....#.....#",
    "##.####.....#",
    "#.....###.###",
    "#.....#.....#",
    "#.....#.....#",
    "#...........#",
    "#.....#....G#",
    "#############",
)
#: The hallway cells of FOUR_ROOMS as (row, col): top, left, right, bottom.
FOUR_ROOMS_HALLWAYS = ((3, 6), (6, 2), (7, 9), (10, 6))
# The layouts of each changing maze: (initial, changed), and the book's change time in steps.
LAYOUTS = {"blocking": (BLOCKING_MAZE, BLOCKING_MAZE_CHANGED, 1000), "shortcut": (SHORTCUT_MAZE, SHORTCUT_MAZE_CHANGED, 3000)}


def _check_layout(layout: Sequence[str]) -> tuple[str, ...]:
    rows = tuple(layout)
    if not rows or any(not isinstance(row, str) for row in rows) or len({len(row) for row in rows}) != 1 or not rows[0]:
        raise MarkovGameError("a maze layout is a non-empty list of strings of one length")
    letters = "".join(rows)
    if set(letters) - set("SG#."):
        raise MarkovGameError(f"a maze layout has only the letters S, G, # and ., got {sorted(set(letters) - set('SG#.'))}")
    if letters.count("S") != 1 or "G" not in letters:
        raise MarkovGameError("a maze layout needs exactly one start S and at least one goal G")
    return rows


def maze_game(layout: Sequence[str], gamma: float = 0.95, name: str | None = None) -> MarkovGame:
    """The one-player MarkovGame of a maze layout (module docstring): deterministic moves, +1 on entering a goal."""
    rows = _check_layout(layout)
    height, width = len(rows), len(rows[0])
    S = height * width
    transitions = np.zeros((S, len(MAZE_ACTIONS), S))
    rewards = np.zeros((1, S, len(MAZE_ACTIONS)))
    terminal = np.array([rows[r][c] == "G" for r in range(height) for c in range(width)])
    for r in range(height):
        for c in range(width):
            for a, (dr, dc) in enumerate(_MOVES):
                nr, nc = r + dr, c + dc
                if rows[r][c] == "G" or not (0 <= nr < height and 0 <= nc < width) or rows[nr][nc] == "#":
                    nr, nc = r, c  # blocked: stay (a goal is absorbing and pays nothing, as terminal states do)
                transitions[r * width + c, a, nr * width + nc] = 1.0
                rewards[0, r * width + c, a] = 1.0 if rows[nr][nc] == "G" and (nr, nc) != (r, c) else 0.0
    start = "".join(rows).index("S")
    initial = np.zeros(S)
    initial[start] = 1.0
    return MarkovGame(
        transitions, rewards, gamma=gamma, initial=initial, terminal=terminal, players=["agent_0"],
        state_names=[f"r{r}c{c} {rows[r][c]}" for r in range(height) for c in range(width)],
        action_names=[list(MAZE_ACTIONS)], name=name,
    )


def _layout_option(layout: Any) -> int:
    if layout not in ("initial", "changed"):
        raise GameOptionError(f"option 'layout' must be initial or changed, got {layout!r}")
    return 0 if layout == "initial" else 1


def dyna_maze(gamma: float = 0.95) -> MarkovGame:
    """The Dyna maze of Example 8.1 (Figure 8.2): 6 × 9, start (2, 0), goal (0, 8), 14 steps at best."""
    return maze_game(DYNA_MAZE, gamma, name="Dyna maze (Sutton & Barto Example 8.1)")


def blocking_maze(layout: str = "initial", gamma: float = 0.95) -> MarkovGame:
    """The blocking maze of Example 8.2 (Figure 8.4): `layout` ``initial`` (gap on the right) or ``changed`` (left)."""
    which = _layout_option(layout)
    return maze_game(LAYOUTS["blocking"][which], gamma, name=f"blocking maze ({layout}; Sutton & Barto Example 8.2)")


def shortcut_maze(layout: str = "initial", gamma: float = 0.95) -> MarkovGame:
    """The shortcut maze of Example 8.3 (Figure 8.5): `layout` ``initial`` (gap on the left) or ``changed`` (both)."""
    which = _layout_option(layout)
    return maze_game(LAYOUTS["shortcut"][which], gamma, name=f"shortcut maze ({layout}; Sutton & Barto Example 8.3)")


def four_rooms(scale: int = 1, gamma: float = 0.95) -> MarkovGame:
    """Sutton, Precup & Singh's (1999) four rooms (`FOUR_ROOMS`): 13 × 13 with walls, +1 at the far corner, 20 steps at best.

    `scale` enlarges it as `scaled_layout` does: at 2, 26 × 26 with hallways two cells wide and a
    2 × 2 goal, 40 steps at best.
    """
    if isinstance(scale, bool) or not isinstance(scale, int) or not 1 <= scale <= 4:
        raise GameOptionError(f"option 'scale' must be an integer from 1 to 4, got {scale!r}")
    layout = FOUR_ROOMS if scale == 1 else scaled_layout(FOUR_ROOMS, scale)
    return maze_game(layout, gamma, name=f"four rooms (Sutton, Precup & Singh 1999), scale {scale}")


def scaled_layout(layout: Sequence[str], factor: int) -> tuple[str, ...]:
    """`layout` at `factor` times the resolution (Example 8.4): every cell a factor × factor block of its letter.

    The start stays one cell, the top-left one of its block (the rest of the block is open); a
    goal becomes a block of goal cells.
    """
    rows = _check_layout(layout)
    if isinstance(factor, bool) or not isinstance(factor, int) or factor < 1:
        raise MarkovGameError(f"a maze is scaled by a positive integer factor, got {factor!r}")
    out = []
    for r, row in enumerate(rows):
        for i in range(factor):
            out.append("".join(("." if (letter == "S" and (i, j) != (0, 0)) else letter)
                               for letter in row for j in range(factor)))
    return tuple(out)


def shortest_path_length(game: MarkovGame, start: int | None = None) -> np.ndarray:
    """Fewest steps from every state to a terminal state of a deterministic maze `game` (-1: none), by BFS backwards.

    With `start` given, just that state's distance (as a 0-d array).
    """
    S = game.num_states
    nxt = np.asarray(game.transitions).argmax(axis=-1)  # [S, A]: deterministic moves
    predecessors: list[list[int]] = [[] for _ in range(S)]
    for s in range(S):
        if not game.terminal[s]:
            for s_next in set(nxt[s].tolist()):
                predecessors[s_next].append(s)
    distance = np.full(S, -1, dtype=np.int64)
    queue = deque(int(s) for s in np.flatnonzero(game.terminal))
    distance[list(queue)] = 0
    while queue:
        s = queue.popleft()
        for p in predecessors[s]:
            if distance[p] < 0:
                distance[p] = distance[s] + 1
                queue.append(p)
    return distance if start is None else np.asarray(distance[start])


class ChangingMazeEnv(MarkovGameEnv):
    """A `MarkovGameEnv` that moves in `before` for its first `change_at` steps and in `after` from then on.

    The count runs over the env's whole life (every `step`, across episodes; `reset` keeps it):
    ``steps_taken`` is its value, ``changed`` whether the second layout is in force. Both games
    must have the same states, players and actions. ``change_at = 0`` starts in `after`.
    """

    def __init__(self, before: MarkovGame, after: MarkovGame, change_at: int, max_steps: int = 100_000,
                 render_mode: str | None = None) -> None:
        """Start in `before` (in `after` when ``change_at`` is 0) with no steps taken."""
        if isinstance(change_at, bool) or not isinstance(change_at, (int, np.integer)) or change_at < 0:
            raise GameOptionError(f"change_at must be a non-negative integer, got {change_at!r}")
        if (before.num_states, before.num_actions, list(before.players)) != (after.num_states, after.num_actions,
                                                                             list(after.players)):
            raise MarkovGameError("the two layouts of a changing maze must have the same states, actions and players")
        super().__init__(before if change_at > 0 else after, max_steps, render_mode)
        self.layouts = (before, after)
        self.change_at = int(change_at)
        self.steps_taken = 0

    @property
    def changed(self) -> bool:
        """True once the second layout is in force."""
        return self.game is self.layouts[1]

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """One step in the layout in force; the `change_at`-th step of the env's life switches to the second."""
        out = super().step(actions)
        self.steps_taken += 1
        if self.steps_taken == self.change_at:
            self.game = self.layouts[1]
        return out


def changing_maze_env(name: str, change_at: int | None = None, gamma: float = 0.95,
                      max_steps: int = 100_000) -> ChangingMazeEnv:
    """The changing maze `name` (``blocking`` or ``shortcut``) switching after `change_at` steps (the book's by default)."""
    if name not in LAYOUTS:
        raise GameOptionError(f"a changing maze is one of {', '.join(LAYOUTS)}, got {name!r}")
    before, after, book = LAYOUTS[name]
    return ChangingMazeEnv(maze_game(before, gamma, name=f"{name} maze"), maze_game(after, gamma, name=f"{name} maze, changed"),
                           book if change_at is None else change_at, max_steps)
