"""MarkovGame: validation, JSON, Littman's soccer, Hu & Wellman's grid game and the sampling env."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from games.errors import GameOptionError, MarkovGameError, PolicyError, UnknownGameError
from games.markov import MARKOV_GAMES, MarkovGame, grid_game, markov_game, soccer

N_, S_, E_, W_, STAND = range(5)
UP, DOWN, LEFT, RIGHT = range(4)


def _chain(num_states: int = 4, actions: tuple[int, ...] = (2, 2)) -> dict:
    """A small valid game: every joint action moves s -> s+1; the last state is terminal."""
    S = num_states
    P = np.zeros((S, *actions, S))
    for s in range(S - 1):
        P[s, ..., s + 1] = 1.0
    P[S - 1, ..., S - 1] = 1.0
    R = np.zeros((len(actions), S, *actions))
    R[0, : S - 1] = 1.0
    R[1, : S - 1] = -1.0
    terminal = np.zeros(S, dtype=bool)
    terminal[-1] = True
    return {"transitions": P, "rewards": R, "gamma": 0.9, "initial": np.eye(S)[0], "terminal": terminal}


# --- validation ------------------------------------------------------------------------------


def test_row_not_summing_to_one_names_state_and_joint_action() -> None:
    args = _chain(5)
    args["transitions"][3, 1, 0] = [0, 0, 0, 0, 0.9]
    with pytest.raises(MarkovGameError) as info:
        MarkovGame(**args)
    assert str(info.value) == (
        "transition probabilities from state 's3' (index 3) under joint action (1, 0) sum to 0.9, not 1"
    )


def test_messages_use_state_and_action_names() -> None:
    args = _chain(3)
    args["transitions"][1, 0, 1] = [0.5, 0.0, 0.0]
    with pytest.raises(MarkovGameError, match=r"state 'mid' \(index 1\) under joint action \(0, 1\) \[l, R\] sum to 0.5"):
        MarkovGame(**args, state_names=["start", "mid", "end"], action_names=[["l", "r"], ["L", "R"]])


def test_negative_probability_and_nan_reward() -> None:
    args = _chain(3)
    args["transitions"][0, 1, 1] = [-0.25, 1.25, 0.0]
    with pytest.raises(MarkovGameError, match=r"from state 's0' \(index 0\) under joint action \(1, 1\) to state 's0' \(index 0\) is -0.25, negative"):
        MarkovGame(**args)
    args = _chain(3)
    args["rewards"][1, 1, 0, 1] = np.nan
    with pytest.raises(MarkovGameError, match=r"reward of player 'player_1' in state 's1' \(index 1\) under joint action \(0, 1\) is nan"):
        MarkovGame(**args)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda a: a.update(transitions=a["transitions"][..., :3]), r"last dimension \(next state\) must equal"),
        (lambda a: a.update(rewards=a["rewards"][:1]), r"rewards have shape \(1, 4, 2, 2\), expected \(2, 4, 2, 2\)"),
        (lambda a: a.update(transitions=np.ones((4, 4))), "at least 3 dimensions"),
        (lambda a: a.update(gamma=1.5), r"gamma must be in \[0, 1\], got 1.5"),
        (lambda a: a.update(gamma="0.9"), "gamma must be a number"),
        (lambda a: a.update(initial=[0.5, 0.4, 0.0, 0.0]), "initial distribution sums to 0.9, not 1"),
        (lambda a: a.update(initial=[0.0, 0.0, 0.0, 1.0]), r"probability 1 on terminal state 's3' \(index 3\)"),
        (lambda a: a.update(initial=[1.0, 0.0]), r"initial must be a distribution over the 4 states, got shape \(2,\)"),
        (lambda a: a.update(terminal=np.ones(4, dtype=bool)), "every state is terminal"),
        (lambda a: a.update(terminal=[True, False]), "terminal must be 4 booleans"),
        (lambda a: a["rewards"].__setitem__((0, 3, 1, 1), 2.0), r"terminal state 's3' \(index 3\) pays player 'player_0' 2 under joint action \(1, 1\)"),
        (lambda a: a["transitions"].__setitem__((3, 0, 0), [0.5, 0, 0, 0.5]), r"terminal state 's3' \(index 3\) must be absorbing"),
    ],
)
def test_inconsistent_games_are_rejected(change, message: str) -> None:
    args = _chain(4)
    change(args)
    with pytest.raises(MarkovGameError, match=message):
        MarkovGame(**args)


def test_names_are_validated() -> None:
    with pytest.raises(MarkovGameError, match="players has 3 names, expected 2"):
        MarkovGame(**_chain(), players=["a", "b", "c"])
    with pytest.raises(MarkovGameError, match=r"state_names\[2\] repeats the name 'x'"):
        MarkovGame(**_chain(), state_names=["x", "y", "x", "z"])


def test_terminal_rows_may_be_omitted_and_flat_joint_actions_unfold() -> None:
    args = _chain(4, actions=(2, 3))
    args["transitions"][3] = 0.0  # a terminal state with no transitions is absorbing
    flat_P = args["transitions"].reshape(4, 6, 4)
    flat_R = args["rewards"].reshape(2, 4, 6)
    game = MarkovGame(flat_P, flat_R, 0.9, args["initial"], args["terminal"], num_actions=(2, 3))
    assert game.num_actions == (2, 3) and game.num_players == 2 and game.num_states == 4
    np.testing.assert_array_equal(game.transitions[3, 1, 2], [0, 0, 0, 1])
    np.testing.assert_array_equal(game.rewards[0, 0], np.ones((2, 3)))
    assert game.is_zero_sum()
    with pytest.raises(ValueError):
        game.transitions[0, 0, 0, 0] = 0.5  # read-only
    with pytest.raises(MarkovGameError, match="does not match num_actions"):
        MarkovGame(flat_P, flat_R, 0.9, args["initial"], args["terminal"], num_actions=(2, 2))


def test_ragged_transitions_name_the_index() -> None:
    args = _chain(3)
    P = args["transitions"].tolist()
    P[1][0][1] = [0.0, 1.0]
    with pytest.raises(MarkovGameError, match=r"transitions\[1\]\[0\]\[1\] has 2 entries, expected 3"):
        MarkovGame(P, args["rewards"], 0.9, args["initial"], args["terminal"])


# --- soccer ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def littman() -> MarkovGame:
    return markov_game("soccer")


def _soccer_state(game: MarkovGame, a: tuple[int, int], b: tuple[int, int], ball: str) -> int:
    return game.state_index(f"A({a[0]},{a[1]}) B({b[0]},{b[1]}) ball:{ball}")


def test_soccer_model_is_valid_and_zero_sum(littman: MarkovGame) -> None:
    assert littman.players == ["A", "B"] and littman.num_actions == (5, 5)
    assert littman.num_states == 20 * 19 * 2 + 3 and littman.gamma == 0.9
    assert littman.is_zero_sum()
    np.testing.assert_allclose(littman.transitions.sum(axis=-1), 1.0, atol=1e-12)
    assert littman.transitions.min() >= 0.0
    assert [littman.state_names[s] for s in np.flatnonzero(littman.terminal)] == ["goal A", "goal B", "draw"]
    start = np.flatnonzero(littman.initial)
    assert [littman.state_names[s] for s in start] == ["A(1,3) B(2,1) ball:A", "A(1,3) B(2,1) ball:B"]
    np.testing.assert_allclose(littman.initial[start], [0.5, 0.5])
    # Every non-terminal step ends in a draw with probability 0.1 unless a goal is scored.
    draw = littman.state_index("draw")
    no_goal = littman.rewards[0] == 0
    np.testing.assert_allclose(littman.transitions[..., draw][~littman.terminal][no_goal[~littman.terminal]], 0.1)


def test_soccer_scoring(littman: MarkovGame) -> None:
    goal_a, goal_b = littman.state_index("goal A"), littman.state_index("goal B")
    # A with the ball at the left edge of a goal row moves W: A scores in either move order, even
    # though B tries to step into A's square (the move is blocked; A keeps the ball).
    s = _soccer_state(littman, (1, 0), (1, 1), "A")
    assert littman.transitions[s, W_, W_, goal_a] == 1.0
    np.testing.assert_array_equal(littman.rewards[:, s, W_, W_], [1.0, -1.0])
    # Off the left edge outside the goal rows is a wall: nothing happens but the 0.1 draw chance.
    s = _soccer_state(littman, (0, 0), (3, 3), "A")
    assert littman.transitions[s, W_, STAND, s] == pytest.approx(0.9)
    assert littman.rewards[0, s, W_, STAND] == 0.0
    # An own goal (A carries the ball off the right edge) scores for B.
    s = _soccer_state(littman, (1, 4), (0, 0), "A")
    assert littman.transitions[s, E_, STAND, goal_b] == 1.0
    np.testing.assert_array_equal(littman.rewards[:, s, E_, STAND], [-1.0, 1.0])


def test_soccer_move_order_and_possession(littman: MarkovGame) -> None:
    # A has the ball at (1,3), B at (1,4) next to B's goal; both move E. A first: A bumps into B,
    # the ball goes to the stationary B, who then scores. B first: B (no ball) is stopped by the
    # edge, then A bumps into B and loses the ball. Each order has probability 1/2.
    s = _soccer_state(littman, (1, 3), (1, 4), "A")
    p = littman.transitions[s, E_, E_]
    assert p[littman.state_index("goal B")] == pytest.approx(0.5)
    assert p[_soccer_state(littman, (1, 3), (1, 4), "B")] == pytest.approx(0.45)
    assert p[littman.state_index("draw")] == pytest.approx(0.05)
    np.testing.assert_allclose(littman.rewards[:, s, E_, E_], [-0.5, 0.5])
    # Head-on: A at (1,2) moves E into B at (1,3) who has the ball and moves W into A. Whoever moves
    # second bumps into the other and hands over whatever it holds.
    s = _soccer_state(littman, (1, 2), (1, 3), "B")
    p = littman.transitions[s, E_, W_]
    assert p[_soccer_state(littman, (1, 2), (1, 3), "A")] == pytest.approx(0.45)
    assert p[s] == pytest.approx(0.45)
    # A plain move: A steps N while B stands, ball stays with B.
    s = _soccer_state(littman, (2, 2), (3, 4), "B")
    assert littman.transitions[s, N_, STAND, _soccer_state(littman, (1, 2), (3, 4), "B")] == pytest.approx(0.9)


def test_soccer_draw_probability_option() -> None:
    game = soccer(draw_probability=0.0)
    s = _soccer_state(game, (0, 0), (3, 3), "A")
    assert game.transitions[s, W_, STAND, s] == 1.0
    assert game.transitions[..., game.state_index("draw")][~game.terminal].max() == 0.0
    with pytest.raises(GameOptionError, match="draw_probability must be in"):
        soccer(draw_probability=1.0)


def test_soccer_random_play_always_terminates(littman: MarkovGame) -> None:
    env = littman.parallel_env(max_steps=1000)
    rng = np.random.default_rng(0)
    ends = {"goal A": 0, "goal B": 0, "draw": 0}
    for episode in range(200):
        obs, infos = env.reset(seed=episode)
        while env.agents:
            actions = {a: int(rng.integers(5)) for a in env.agents}
            obs, rewards, terms, truncs, infos = env.step(actions)
        assert all(terms.values()) and not any(truncs.values())
        ends[littman.state_names[infos["A"]["state"]]] += 1
        assert obs["A"][infos["A"]["state"]] == 1.0 and obs["A"].sum() == 1.0
    assert sum(ends.values()) == 200
    # With the 0.1 draw chance most random games are draws, but goals do happen.
    assert ends["draw"] > 100 and ends["goal A"] + ends["goal B"] > 0


# --- grid game -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def hu_wellman() -> MarkovGame:
    return markov_game("grid_game")


def test_grid_game_model(hu_wellman: MarkovGame) -> None:
    assert hu_wellman.num_actions == (4, 4) and hu_wellman.gamma == 0.99
    assert hu_wellman.num_states == 8 * 8 - 7 + 3  # distinct cells, nobody already home, 3 endings
    np.testing.assert_array_equal(grid_game(gamma=0.5).transitions, hu_wellman.transitions)
    assert not hu_wellman.is_zero_sum()
    start = hu_wellman.state_index("(2,0) (2,2)")
    assert hu_wellman.initial[start] == 1.0
    np.testing.assert_allclose(hu_wellman.transitions.sum(axis=-1), 1.0)
    # Deterministic: every row is one-hot.
    assert np.all(hu_wellman.transitions.max(axis=-1) == 1.0)


def test_grid_game_collision_bounces_back_with_minus_one(hu_wellman: MarkovGame) -> None:
    start = hu_wellman.state_index("(2,0) (2,2)")
    assert hu_wellman.transitions[start, RIGHT, LEFT, start] == 1.0
    np.testing.assert_array_equal(hu_wellman.rewards[:, start, RIGHT, LEFT], [-1.0, -1.0])
    # Bumping into a player who stays put (pushed against the wall) is a collision too.
    s = hu_wellman.state_index("(2,1) (2,2)")
    assert hu_wellman.transitions[s, RIGHT, RIGHT, s] == 1.0
    np.testing.assert_array_equal(hu_wellman.rewards[:, s, RIGHT, RIGHT], [-1.0, -1.0])
    # Walking off the grid is not a collision: both stay, reward 0.
    assert hu_wellman.transitions[start, DOWN, DOWN, start] == 1.0
    np.testing.assert_array_equal(hu_wellman.rewards[:, start, DOWN, DOWN], [0.0, 0.0])
    # Swapping places is allowed.
    s = hu_wellman.state_index("(1,0) (1,1)")
    assert hu_wellman.transitions[s, RIGHT, LEFT, hu_wellman.state_index("(1,1) (1,0)")] == 1.0


def test_grid_game_goals(hu_wellman: MarkovGame) -> None:
    s = hu_wellman.state_index("(0,1) (1,2)")
    # player_0 steps into its goal (0,2); player_1 steps into the same cell: no collision in a goal.
    assert hu_wellman.transitions[s, RIGHT, UP, hu_wellman.state_index("goal player_0")] == 1.0
    np.testing.assert_array_equal(hu_wellman.rewards[:, s, RIGHT, UP], [100.0, 0.0])
    s = hu_wellman.state_index("(1,2) (1,0)")
    assert hu_wellman.transitions[s, UP, UP, hu_wellman.state_index("goal both")] == 1.0
    np.testing.assert_array_equal(hu_wellman.rewards[:, s, UP, UP], [100.0, 100.0])


def test_grid_game_shortest_path_value(hu_wellman: MarkovGame) -> None:
    """Both players walking straight to their goals reach them after 4 steps: return 100 * 0.99**3."""
    env = hu_wellman.parallel_env(max_steps=10)
    env.reset(seed=0)
    # player_0 goes up the left column then right; player_1 goes left along the bottom then up,
    # so they never want the same cell (going straight up both would collide at (0,1)).
    plan = [(UP, LEFT), (UP, LEFT), (RIGHT, UP), (RIGHT, UP)]
    returns = np.zeros(2)
    for t, (a0, a1) in enumerate(plan):
        obs, rewards, terms, truncs, infos = env.step({"player_0": a0, "player_1": a1})
        returns += hu_wellman.gamma**t * np.array([rewards["player_0"], rewards["player_1"]])
    assert all(terms.values()) and hu_wellman.state_names[infos["player_0"]["state"]] == "goal both"
    np.testing.assert_allclose(returns, [100 * 0.99**3] * 2)


# --- JSON --------------------------------------------------------------------------------------------


def test_json_round_trip(tmp_path, hu_wellman: MarkovGame) -> None:
    path = tmp_path / "grid.json"
    hu_wellman.to_json(path)
    loaded = MarkovGame.from_json(path)
    np.testing.assert_array_equal(loaded.transitions, hu_wellman.transitions)
    np.testing.assert_array_equal(loaded.rewards, hu_wellman.rewards)
    np.testing.assert_array_equal(loaded.initial, hu_wellman.initial)
    np.testing.assert_array_equal(loaded.terminal, hu_wellman.terminal)
    assert loaded.gamma == 0.99 and loaded.players == hu_wellman.players
    assert loaded.state_names == hu_wellman.state_names and loaded.action_names == hu_wellman.action_names


def test_json_minimal_file(tmp_path) -> None:
    data = {
        "gamma": 0.5,
        "states": [
            {"name": "play", "rewards": [[[1, -1], [-1, 1]], [[-1, 1], [1, -1]]],
             "transitions": [[[0.5, 0.5], [0, 1]], [[0, 1], [0.5, 0.5]]]},
            {"name": "over", "terminal": True},
        ],
    }
    path = tmp_path / "pennies.json"
    path.write_text(json.dumps(data))
    game = MarkovGame.from_json(path)
    assert game.name == "pennies" and game.num_states == 2 and game.num_actions == (2, 2)
    np.testing.assert_array_equal(game.initial, [1.0, 0.0])
    np.testing.assert_array_equal(game.transitions[1, 1, 0], [0.0, 1.0])  # the terminal self-loop
    assert game.is_zero_sum()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "the file is empty"),
        ("{", "not valid JSON"),
        ('{"states": []}', "missing the 'gamma' key"),
        ('{"gamma": 0.9, "states": [], "extra": 1}', "unknown key 'extra'"),
        ('{"gamma": 0.9, "states": [{"name": "a", "terminal": true}]}', "every state is terminal"),
        (
            '{"gamma": 0.9, "states": [{"name": "a", "rewards": [[[0, 1]], [[0]]], "transitions": [[[1]]]}]}',
            r"state 'a' \(index 0\): rewards are ragged: rewards\[1\]\[0\] has 1 entry, expected 2",
        ),
        ('{"gamma": 0.9, "states": [{"name": "a", "rewards": [[1]]}]}', r"state 'a' \(index 0\) is not terminal but has no 'transitions'"),
        (
            '{"gamma": 0.9, "states": [{"name": "end", "terminal": true}, {"name": "a", "rewards": [[[0]]], "transitions": [[[0, 1]]]}]}',
            r"state 'a' \(index 1\): rewards have shape \(1, 1, 1\): 1 player\(s\) need 1 action dimensions, got 2",
        ),
        (
            '{"gamma": 0.9, "states": [{"name": "a", "rewards": [[[0]], [[0]]], "transitions": [[[0.5, 0.4]]]},'
            ' {"name": "b", "terminal": true}]}',
            r"from state 'a' \(index 0\) under joint action \(0, 0\) sum to 0.9, not 1",
        ),
        (
            '{"gamma": 0.9, "states": [{"name": "a", "rewards": [[[0]], [[0]]], "transitions": [[[1]]]},'
            ' {"name": "b", "terminal": true}]}',
            r"state 'a' \(index 0\): transitions have shape \(1, 1, 1\), expected \(1, 1, 2\)",
        ),
    ],
)
def test_malformed_json_gives_one_clear_line(tmp_path, content: str, message: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(MarkovGameError, match=message) as info:
        MarkovGame.from_json(path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_missing_json_file(tmp_path) -> None:
    with pytest.raises(MarkovGameError, match="no such file"):
        MarkovGame.from_json(tmp_path / "nope.json")


# --- the env ----------------------------------------------------------------------------------------


def test_catalogue() -> None:
    assert MARKOV_GAMES == ("soccer", "grid_game")
    with pytest.raises(UnknownGameError, match="unknown Markov game 'socer'"):
        markov_game("socer")


def test_envs_pass_pettingzoo_api_and_seed_tests(littman: MarkovGame, hu_wellman: MarkovGame) -> None:
    for game in (littman, hu_wellman):
        parallel_api_test(game.parallel_env(max_steps=20), num_cycles=30)
        parallel_seed_test(lambda: game.parallel_env(max_steps=20), num_cycles=30)
    api_test(hu_wellman.env(max_steps=10), num_cycles=20)


def test_env_is_reproducible_and_pays_model_rewards(littman: MarkovGame) -> None:
    def trajectory(seed: int) -> list[tuple[int, float]]:
        env = littman.parallel_env(max_steps=50)
        rng = np.random.default_rng(7)
        _, infos = env.reset(seed=seed)
        out = [(infos["A"]["state"], 0.0)]
        while env.agents:
            state = out[-1][0]
            actions = {"A": int(rng.integers(5)), "B": int(rng.integers(5))}
            _, rewards, _, _, infos = env.step(actions)
            assert rewards["A"] == littman.rewards[0, state, actions["A"], actions["B"]]
            assert rewards["B"] == -rewards["A"]
            assert littman.transitions[state, actions["A"], actions["B"], infos["A"]["state"]] > 0
            out.append((infos["A"]["state"], rewards["A"]))
        return out

    assert trajectory(3) == trajectory(3)
    assert any(trajectory(3) != trajectory(s) for s in range(4, 8))


def test_time_limit_is_truncation_not_termination(hu_wellman: MarkovGame) -> None:
    env = hu_wellman.parallel_env(max_steps=3)
    obs, infos = env.reset(seed=0)
    start = infos["player_0"]["state"]
    for t in range(3):
        obs, rewards, terms, truncs, infos = env.step({"player_0": DOWN, "player_1": DOWN})  # into the wall
        assert infos["player_1"]["state"] == start and rewards == {"player_0": 0.0, "player_1": 0.0}
    assert not any(terms.values()) and all(truncs.values()) and env.agents == []


def test_env_rejects_bad_options_and_actions(hu_wellman: MarkovGame) -> None:
    with pytest.raises(GameOptionError, match="max_steps must be at least 1, got 0"):
        hu_wellman.parallel_env(max_steps=0)
    env = hu_wellman.parallel_env()
    env.reset(seed=1)
    with pytest.raises(PolicyError, match="action 4 of agent 'player_0' is out of range"):
        env.step({"player_0": 4, "player_1": 0})
    with pytest.raises(PolicyError, match="no action for agent 'player_1'"):
        env.step({"player_0": 0})


def test_ansi_render(hu_wellman: MarkovGame) -> None:
    env = hu_wellman.parallel_env(render_mode="ansi")
    env.reset(seed=0)
    env.step({"player_0": UP, "player_1": LEFT})
    assert env.render() == "step 1: state '(1,0) (2,1)' after player_0: up (+0), player_1: left (+0)"


# --- state-dependent action sets ---------------------------------------------------------------

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "markov_state_actions.json"


@pytest.fixture(scope="module")
def ragged() -> MarkovGame:
    """A 2x2 stage game, then a 2x3 one, an absorbing 1x1 state and a terminal state (examples/)."""
    return MarkovGame.from_json(EXAMPLE)


def test_state_dependent_action_sets_load_padded_with_masks(ragged: MarkovGame) -> None:
    assert ragged.num_actions == (2, 3) and not ragged.uniform_actions
    np.testing.assert_array_equal(ragged.state_actions, [[2, 2], [2, 3], [1, 1], [2, 3]])
    np.testing.assert_array_equal(ragged.action_masks[1][0], [True, True, False])
    np.testing.assert_array_equal(ragged.action_masks[0][2], [True, False])
    assert ragged.joint_actions("toll") == [(0, 0)] and ragged.legal_actions("duel", 1) == [0, 1, 2]
    assert len(ragged.joint_actions("pennies")) == 4 and ragged.joint_action_mask.sum() == 4 + 6 + 1 + 6
    # Padded entries hold 0: no reward and no transition outside a state's action sets.
    assert np.all(ragged.rewards[:, 0, :, 2] == 0) and np.all(ragged.transitions[0, :, 2] == 0)
    assert np.all(ragged.transitions[2][~ragged.joint_action_mask[2]] == 0)
    assert ragged.transitions[2, 0, 0, 2] == 1.0 and ragged.rewards[0, 2, 0, 0] == 0.1
    assert ragged.is_zero_sum() and "state-dependent" in repr(ragged)


def test_state_dependent_json_round_trip(tmp_path, ragged: MarkovGame) -> None:
    path = tmp_path / "ragged.json"
    ragged.to_json(path)
    saved = json.loads(path.read_text())
    assert np.shape(saved["states"][1]["rewards"]) == (2, 2, 3) and np.shape(saved["states"][2]["transitions"]) == (1, 1, 4)
    loaded = MarkovGame.from_json(path)
    for field in ("transitions", "rewards", "initial", "terminal", "state_actions"):
        np.testing.assert_array_equal(getattr(loaded, field), getattr(ragged, field))
    assert loaded.action_names == ragged.action_names == [["r0", "r1"], ["c0", "c1", "c2"]]


def test_uniform_games_keep_their_format(tmp_path, littman: MarkovGame, hu_wellman: MarkovGame) -> None:
    assert littman.uniform_actions and littman.num_actions == (5, 5)
    assert np.all(littman.state_actions == 5) and littman.joint_action_mask.all()
    path = tmp_path / "grid.json"
    hu_wellman.to_json(path)
    states = json.loads(path.read_text())["states"]
    assert "rewards" not in states[-1] and np.shape(states[0]["rewards"]) == (2, 4, 4)
    assert MarkovGame.from_json(path).uniform_actions
    env = littman.parallel_env()
    observations, infos = env.reset(seed=0)
    assert set(infos["A"]) == {"state"} and observations["A"].shape == (littman.num_states,)  # no mask needed
    assert env.observation_space("A") == env.observation_space("A") and env.observation_space("A").shape == (763,)


def test_padded_arrays_with_per_state_counts() -> None:
    P = np.zeros((3, 2, 3, 3))
    R = np.zeros((2, 3, 2, 3))
    P[0, :, :2, 1] = 1.0  # state 0: 2x2
    P[1, :1, :1, 2] = 1.0  # state 1: 1x1
    P[0, :, 2] = np.nan  # outside state 0's action sets: ignored
    R[0, 0, :, :2] = [[1, -1], [-1, 1]]
    R[1, 0] = -R[0, 0]
    R[0, 1, 1, 2] = 7.0  # ignored too
    game = MarkovGame(P, R, 0.5, [1, 0, 0], [False, False, True], num_actions=[[2, 2], [1, 1], [2, 3]])
    assert game.num_actions == (2, 3) and np.all(np.isfinite(game.transitions)) and game.rewards[0, 1].sum() == 0
    with pytest.raises(MarkovGameError, match=r"state 's1' \(index 1\) under joint action \(0, 0\) sum to 0"):
        P2 = P.copy()
        P2[1, 0, 0, 2] = 0.0
        MarkovGame(P2, R, 0.5, [1, 0, 0], [False, False, True], num_actions=[[2, 2], [1, 1], [2, 3]])
    with pytest.raises(MarkovGameError, match=r"num_actions\[1\]\[0\] must be a positive integer, got 0"):
        MarkovGame(P, R, 0.5, [1, 0, 0], [False, False, True], num_actions=[[2, 2], [0, 1], [2, 3]])
    with pytest.raises(MarkovGameError, match="num_actions has 2 rows, expected 3"):
        MarkovGame(P, R, 0.5, [1, 0, 0], [False, False, True], num_actions=[[2, 2], [1, 1]])


@pytest.mark.parametrize(
    ("states", "message"),
    [
        (
            '[{"name": "a", "rewards": [[[0, 1]], [[0, -1]]], "transitions": [[[0, 1]]]}, {"name": "b", "terminal": true}]',
            r"state 'a' \(index 0\): transitions have shape \(1, 1, 2\), expected \(1, 2, 2\)",
        ),
        (
            '[{"name": "a", "rewards": [[[0]], [[0]]], "transitions": [[[0, 1]]]}, {"name": "b", "rewards": [[0, 1], [0, 1]], "transitions": [[1, 1]]}]',
            r"state 'b' \(index 1\): rewards have shape \(2, 2\), expected 2 tables \[A_1\]...\[A_2\], one per player",
        ),
    ],
)
def test_state_dependent_shapes_are_checked(tmp_path, states: str, message: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text('{"gamma": 0.9, "states": ' + states + "}")
    with pytest.raises(MarkovGameError, match=message):
        MarkovGame.from_json(path)


def test_env_masks_and_uniform_play_only_emit_legal_actions(ragged: MarkovGame) -> None:
    from marl.play import play_episodes

    parallel_api_test(ragged.parallel_env(max_steps=20), num_cycles=30)  # samples from the masks
    parallel_seed_test(lambda: ragged.parallel_env(max_steps=20), num_cycles=30)
    api_test(ragged.env(max_steps=10), num_cycles=20)
    env = ragged.parallel_env(max_steps=30)
    assert env.observation_space("col")["action_mask"].shape == (3,)
    rng = np.random.default_rng(0)
    steps = 0
    for episode in range(300):
        observations, infos = env.reset(seed=episode)
        while env.agents:
            state = infos["row"]["state"]
            actions = {}
            for i, agent in enumerate(env.agents):
                mask = observations[agent]["action_mask"]
                assert mask.dtype == np.int8 and observations[agent]["observation"][state] == 1.0
                np.testing.assert_array_equal(mask, ragged.action_masks[i][state])
                actions[agent] = int(rng.choice(np.flatnonzero(mask)))
            observations, rewards, _, _, infos = env.step(actions)
            assert rewards["row"] == ragged.rewards[0, state, actions["row"], actions["col"]]
            steps += 1
    assert steps > 1000
    env.reset(seed=0)
    env.step({"row": 0, "col": 0})  # pennies -> duel, where c2 is legal
    env.step({"row": 0, "col": 2})  # duel -> toll, a 1x1 state
    with pytest.raises(PolicyError, match=r"action 1 of agent 'row' is not legal in state 'toll' \(index 2\)"):
        env.step({"row": 1, "col": 0})

    # marl's uniform random policy reads the mask from the infos; the env raises on any illegal action.
    stats = play_episodes(ragged.parallel_env(max_steps=30), episodes=200, seed=3)
    assert len(stats.lengths) == 200 and sum(stats.lengths) > 1000


def test_collector_hands_learners_the_masks(ragged: MarkovGame) -> None:
    from marl.collector import VectorCollector
    from marl.play import UniformRandomPolicy

    env = ragged.parallel_env()
    policies = {a: UniformRandomPolicy(env.action_space(a)) for a in env.possible_agents}
    out = VectorCollector(lambda: ragged.parallel_env(max_steps=30), 4, seed=0).collect(policies, 500)
    for i, agent in enumerate(env.possible_agents):
        batch = out[agent]
        states = batch.obs.argmax(axis=1)
        assert len(batch) > 1000 and set(states) == {0, 1, 2}
        np.testing.assert_array_equal(batch.legal_mask.astype(bool), ragged.action_masks[i][states])
        assert np.all(batch.actions < ragged.state_actions[states, i])
        # Every legal action is taken somewhere: the masks restrict, they do not freeze.
        assert set(batch.actions.tolist()) == set(range(ragged.num_actions[i]))
