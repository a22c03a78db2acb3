"""games.mazes: Sutton & Barto's Dyna, blocking and shortcut mazes, their registration, and the env that changes mid-run."""

from __future__ import annotations

import numpy as np
import pytest

import games
from games import mazes
from games.errors import GameOptionError, MarkovGameError
from games.mdp import grid_layout, reachable_states

UP, DOWN, RIGHT, LEFT = range(4)
AGENT = "agent_0"


def cell(row: int, col: int) -> int:
    return row * 9 + col


def test_the_dyna_maze_is_example_8_1() -> None:
    game = mazes.dyna_maze()
    assert (game.num_states, game.num_actions, game.gamma) == (54, (4,), 0.95)
    assert game.initial[cell(2, 0)] == 1.0 and np.flatnonzero(game.terminal).tolist() == [cell(0, 8)]
    layout = grid_layout(game)
    assert layout is not None and (layout.rows, layout.cols) == (6, 9)
    walls = sorted((r, c) for r in range(6) for c in range(9) if layout.letters[r][c] == "#")
    assert walls == [(0, 7), (1, 2), (1, 7), (2, 2), (2, 7), (3, 2), (4, 5)]
    # The paying steps are those into the goal: from below it, and from the wall cell on its left, which no
    # episode occupies (a wall cell moves as an open one, for a change that builds a wall under the agent).
    assert np.flatnonzero(game.rewards[0]).tolist() == [cell(0, 7) * 4 + RIGHT, cell(1, 8) * 4 + UP]
    assert game.rewards[0, cell(1, 8), UP] == 1.0 and not reachable_states(game)[cell(0, 7)]
    assert mazes.shortest_path_length(game, cell(2, 0)) == 14
    nxt = game.transitions.argmax(axis=-1)
    assert nxt[cell(2, 1), RIGHT] == cell(2, 1)  # into the wall of column 2: stay
    assert nxt[cell(0, 0), UP] == cell(0, 0) and nxt[cell(0, 0), LEFT] == cell(0, 0)  # off the grid: stay
    assert nxt[cell(4, 4), RIGHT] == cell(4, 4) and nxt[cell(3, 5), DOWN] == cell(3, 5)  # the wall at (4, 5)
    assert nxt[cell(3, 3), LEFT] == cell(3, 3) and nxt[cell(3, 6), RIGHT] == cell(3, 7)
    assert np.all(game.transitions.max(axis=-1) == 1.0)  # deterministic


def test_registered_mazes_are_the_modules_games() -> None:
    assert np.array_equal(games.model("markov/dyna_maze").transitions, mazes.dyna_maze().transitions)
    for name in ("blocking_maze", "shortcut_maze"):
        for layout in ("initial", "changed"):
            model = games.model(f"markov/{name}?layout={layout}")
            assert np.array_equal(model.transitions, getattr(mazes, name)(layout).transitions)
        assert games.spec(f"markov/{name}").players() == 1 and games.spec(f"markov/{name}").exact_model == "markov"
    env = games.make("markov/dyna_maze")
    assert env.max_steps == 100_000 and env.possible_agents == [AGENT]
    with pytest.raises(GameOptionError, match="option 'layout' must be initial or changed"):
        games.model("markov/blocking_maze?layout=later")


def test_the_blocking_and_shortcut_mazes_change_their_shortest_paths() -> None:
    start = cell(5, 3)
    blocking, blocked = mazes.blocking_maze(), mazes.blocking_maze("changed")
    shortcut, opened = mazes.shortcut_maze(), mazes.shortcut_maze("changed")
    assert [mazes.shortest_path_length(g, start).item() for g in (blocking, blocked, shortcut, opened)] == [10, 16, 16, 10]
    for game in (blocking, blocked, shortcut, opened):
        assert game.initial[start] == 1.0 and np.flatnonzero(game.terminal).tolist() == [cell(0, 8)]
    # The right-hand gap: open in the initial blocking maze and the changed shortcut maze, a wall otherwise.
    for game, right_open, left_open in ((blocking, True, False), (blocked, False, True), (shortcut, False, True),
                                        (opened, True, True)):
        nxt = game.transitions.argmax(axis=-1)
        assert (nxt[cell(4, 8), UP] == cell(3, 8)) == right_open
        assert (nxt[cell(4, 0), UP] == cell(3, 0)) == left_open
        assert all(nxt[cell(4, c), UP] == cell(4, c) for c in range(1, 8))  # the wall between


def test_scaled_layout_refines_every_cell() -> None:
    big = mazes.scaled_layout(mazes.DYNA_MAZE, 2)
    assert len(big) == 12 and {len(row) for row in big} == {18}
    letters = "".join(big)
    assert letters.count("S") == 1 and big[4][0] == "S" and letters.count("G") == 4 and letters.count("#") == 28
    assert mazes.shortest_path_length(mazes.maze_game(big), letters.index("S")) == 27
    assert mazes.scaled_layout(mazes.DYNA_MAZE, 1) == mazes.DYNA_MAZE
    with pytest.raises(MarkovGameError, match="positive integer factor"):
        mazes.scaled_layout(mazes.DYNA_MAZE, 0)
    with pytest.raises(MarkovGameError, match="exactly one start"):
        mazes.maze_game(("S.S", "..G"))
    with pytest.raises(MarkovGameError, match="only the letters"):
        mazes.maze_game(("S.x", "..G"))


def _walk(env: mazes.ChangingMazeEnv, actions: list[int]) -> int:
    for action in actions:
        _, _, _, _, infos = env.step({AGENT: action})
    return infos[AGENT]["state"]


@pytest.mark.parametrize(("change_at", "expected"), [(6, cell(3, 0)), (7, cell(4, 0))])
def test_the_changing_maze_switches_after_change_at_steps_of_its_life(change_at: int, expected: int) -> None:
    env = mazes.changing_maze_env("blocking", change_at)
    env.reset(seed=0)
    assert _walk(env, [DOWN, DOWN]) == cell(5, 3)  # two steps against the bottom edge
    env.reset()  # the count goes on across episodes
    assert env.steps_taken == 2 and not env.changed
    assert _walk(env, [LEFT, LEFT, LEFT, UP]) == cell(4, 0)  # steps 3-6
    assert env.changed == (change_at == 6)
    # Step 7 tries the left end of the wall: open once the maze has changed, a wall before.
    assert _walk(env, [UP]) == expected
    assert env.steps_taken == 7 and env.changed


def test_the_changing_maze_checks_its_arguments() -> None:
    assert mazes.changing_maze_env("shortcut").change_at == 3000 and mazes.changing_maze_env("blocking").change_at == 1000
    assert mazes.changing_maze_env("shortcut", 0).changed
    with pytest.raises(GameOptionError, match="change_at must be a non-negative integer"):
        mazes.changing_maze_env("blocking", -1)
    with pytest.raises(GameOptionError, match="a changing maze is one of blocking, shortcut"):
        mazes.changing_maze_env("dyna")
    with pytest.raises(MarkovGameError, match="same states"):
        mazes.ChangingMazeEnv(mazes.dyna_maze(), mazes.maze_game(mazes.scaled_layout(mazes.DYNA_MAZE, 2)), 5)


def test_four_rooms_is_sutton_precup_and_singh_figure_2() -> None:
    game = mazes.four_rooms()
    start = int(np.argmax(game.initial))
    assert game.num_states == 169 and start == 1 * 13 + 1
    assert int(mazes.shortest_path_length(game, start)) == 20
    assert np.flatnonzero(game.terminal).tolist() == [11 * 13 + 11]
    rows = mazes.FOUR_ROOMS
    for r, c in mazes.FOUR_ROOMS_HALLWAYS:  # an open cell in a wall: walls on two opposite sides
        assert rows[r][c] == "."
        assert (rows[r - 1][c] == rows[r + 1][c] == "#") or (rows[r][c - 1] == rows[r][c + 1] == "#")
    assert games.model("markov/four_rooms").num_states == 169
    double = games.model("markov/four_rooms?scale=2")
    assert double.num_states == 26 * 26 and int(double.terminal.sum()) == 4
    assert int(mazes.shortest_path_length(double, int(np.argmax(double.initial)))) == 40
    with pytest.raises(GameOptionError, match="option 'scale' must be an integer from 1 to 4"):
        mazes.four_rooms(scale=5)
