"""Tests of the OpenSpiel PettingZoo adapters (games/openspiel_env.py).

Exact anchors are computed here with OpenSpiel itself (expected_game_score.policy_value under
uniform policies), never copied numbers, and every Monte-Carlo tolerance is derived from the
sample's own standard error.
"""

from __future__ import annotations

import warnings

import numpy as np
import pyspiel
import pytest
from open_spiel.python import policy as os_policy
from open_spiel.python.algorithms import expected_game_score
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

import games
from games.errors import GameOptionError, UnknownGameError
from games.openspiel_env import (
    OpenSpielAECEnv,
    OpenSpielParallelEnv,
    agent_name,
    info_state_key,
    legal_mask,
    load_game,
    observation_vector,
)

TURN_BASED = [
    ("kuhn_poker", {}),
    ("kuhn_poker", {"players": 3}),
    ("leduc_poker", {}),
    ("liars_dice", {}),
    ("tic_tac_toe", {}),
    ("connect_four", {}),
]
SIMULTANEOUS = [("goofspiel", {"num_cards": 4}), ("matrix_rps", {})]


def _uniform_value(game: pyspiel.Game) -> np.ndarray:
    uniform = os_policy.UniformRandomPolicy(game)
    return np.asarray(expected_game_score.policy_value(game.new_initial_state(), [uniform] * game.num_players()))


def _random_play(env: OpenSpielAECEnv, episodes: int, seed: int) -> dict[str, np.ndarray]:
    """Uniform play over the action mask; per-episode rewards seen through last(), true returns, moves."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    index = {agent: i for i, agent in enumerate(env.possible_agents)}
    seen = np.zeros((episodes, env.num_agents))
    returns = np.zeros((episodes, env.num_agents))
    moves = np.zeros(episodes, dtype=np.int64)
    truncated = False
    for episode in range(episodes):
        env.reset()
        row = seen[episode]
        while env.agents:
            agent = env.agent_selection
            obs, reward, terminated, trunc, _ = env.last()
            row[index[agent]] += reward
            truncated |= trunc
            if terminated:
                if agent == env.possible_agents[0]:
                    returns[episode] = env.state.returns()
                env.step(None)
            else:
                legal = np.flatnonzero(obs["action_mask"])
                env.step(int(legal[rng.integers(len(legal))]))
                moves[episode] += 1
    assert not truncated, "OpenSpiel games end by themselves; nothing may be truncated"
    return {"seen": seen, "returns": returns, "moves": moves}


# --- the contract tests ------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "params"), TURN_BASED, ids=lambda x: str(x))
def test_aec_api(name, params):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api_test(OpenSpielAECEnv(load_game(name, params)), num_cycles=200)
    # Only api_test's generic advice about Dict(observation, action_mask) observations, which
    # it gives PettingZoo's own classic games too; anything else would be a finding.
    advice = ("Observation is not a NumPy array", "Observation space for each agent probably should be")
    assert [str(w.message) for w in caught if not str(w.message).startswith(advice)] == []


@pytest.mark.parametrize(("name", "params"), SIMULTANEOUS + [("repeated_game", {"stage_game": "matrix_rps", "num_repetitions": 3})], ids=lambda x: str(x))
def test_parallel_api(name, params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(OpenSpielParallelEnv(load_game(name, params)), num_cycles=200)


@pytest.mark.parametrize("name", ["kuhn_poker", "leduc_poker", "liars_dice"])
def test_aec_seed_test(name):
    seed_test(lambda: OpenSpielAECEnv(load_game(name, {})), num_cycles=50)


def test_parallel_seed_test_matrix_rps():
    # PettingZoo's parallel_seed_test samples actions without the mask, so it only fits games
    # where every action is always legal; goofspiel is checked with masks below.
    parallel_seed_test(lambda: OpenSpielParallelEnv(load_game("matrix_rps", {})), num_cycles=10)


def _goofspiel_trace(seed: int) -> list:
    env = OpenSpielParallelEnv(load_game("goofspiel", {"num_cards": 4}))
    rng = np.random.default_rng(123)
    obs, _ = env.reset(seed=seed)
    trace = [env.state.history()]
    while env.agents:
        actions = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
        obs, rewards, terms, truncs, _ = env.step(actions)
        trace.append((env.state.history(), sorted(rewards.items()), sorted(terms.items())))
    return trace


def test_goofspiel_seeded_chance_is_deterministic_and_seed_dependent():
    assert _goofspiel_trace(5) == _goofspiel_trace(5)
    first_point_cards = {_goofspiel_trace(seed)[0][0] for seed in range(12)}
    assert len(first_point_cards) > 1, "the point-card order must come from the env's seeded generator"


# --- the observation convention -------------------------------------------------------------------


@pytest.mark.parametrize(("name", "params"), TURN_BASED + [("hanabi", {})], ids=lambda x: str(x))
def test_aec_observations_follow_the_shared_convention(name, params):
    game = load_game(name, params)
    env = OpenSpielAECEnv(game)
    rng = np.random.default_rng(0)
    game_type = game.get_type()
    for episode in range(3):
        env.reset(seed=episode)
        while env.agents:
            agent = env.agent_selection
            player = env.player(agent)
            state = env.state
            assert not state.is_chance_node(), "agents never see chance nodes"
            obs, _, terminated, _, _ = env.last()
            for other in env.agents:  # every agent's view, not only the mover's
                view = env.observe(other)
                expected = (
                    state.information_state_tensor(env.player(other))
                    if game_type.provides_information_state_tensor
                    else state.observation_tensor(env.player(other))
                )
                np.testing.assert_array_equal(view["observation"], np.asarray(expected, dtype=np.float32))
                np.testing.assert_array_equal(view["observation"], observation_vector(state, env.player(other)))
                assert view["observation"].dtype == np.float32
                np.testing.assert_array_equal(view["action_mask"], legal_mask(state, env.player(other)))
            key = env.info_state_key(agent)
            assert key == info_state_key(state, player)
            assert key == (
                state.information_state_string(player)
                if game_type.provides_information_state_string
                else state.observation_string(player)
            )
            if terminated:
                assert not obs["action_mask"].any()
                env.step(None)
            else:
                mask = obs["action_mask"]
                assert mask.dtype == np.int8 and mask.shape == (game.num_distinct_actions(),)
                assert list(np.flatnonzero(mask)) == state.legal_actions(player)
                env.step(int(rng.choice(np.flatnonzero(mask))))


def test_helpers_on_kuhn_poker():
    game = load_game("kuhn_poker", {})
    state = game.new_initial_state()
    state.apply_action(2)  # player 0 holds the king
    state.apply_action(0)  # player 1 holds the jack
    vector = observation_vector(state, 0)
    assert vector.dtype == np.float32 and vector.shape == (11,)
    # Kuhn's information-state tensor: [is player 0, is player 1, J, Q, K, betting history...]
    np.testing.assert_array_equal(vector[:5], [1, 0, 0, 0, 1])
    np.testing.assert_array_equal(observation_vector(state, 1)[:5], [0, 1, 1, 0, 0])
    assert info_state_key(state, 0) == "2" and info_state_key(state, 1) == "0"
    np.testing.assert_array_equal(legal_mask(state, 0), [1, 1])
    np.testing.assert_array_equal(legal_mask(state, 1), [0, 0])  # not player 1's turn
    assert legal_mask(state, 0).dtype == np.int8
    state.apply_action(1)  # player 0 bets
    assert info_state_key(state, 1) == "0b"


def test_helpers_fall_back_to_observation_tensor_and_string():
    game = load_game("tic_tac_toe", {})  # no information-state tensor
    state = game.new_initial_state()
    state.apply_action(4)
    vector = observation_vector(state, 1)
    assert vector.shape == (27,)  # 3 planes (empty, o, x) of 3x3, flattened
    np.testing.assert_array_equal(vector, np.asarray(state.observation_tensor(1), dtype=np.float32))
    # liars_dice has an information-state string but no observation string: the former wins.
    dice = load_game("liars_dice", {})
    state = dice.new_initial_state()
    state.apply_action(0)
    state.apply_action(5)
    assert info_state_key(state, 0) == state.information_state_string(0)


def test_goofspiel_simultaneous_nodes_observe_information_state():
    env = OpenSpielParallelEnv(load_game("goofspiel", {"num_cards": 4}))
    obs, infos = env.reset(seed=3)
    state = env.state
    assert state.is_simultaneous_node()
    for agent in env.possible_agents:
        np.testing.assert_array_equal(obs[agent]["observation"], state.information_state_tensor(env.player(agent)))
        np.testing.assert_array_equal(obs[agent]["action_mask"], [1, 1, 1, 1])
        assert obs[agent]["observation"].shape == env.observation_space(agent)["observation"].shape == (46,)


# --- values of uniform random play --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "params", "episodes"),
    # Kuhn returns have a standard deviation of about 1.45, so over 20,000 episodes the
    # standard error is 0.010 and a 0.02 tolerance would be only 2 SE (a 1-in-20 false alarm);
    # 80,000 episodes make 0.02 about 4 SE. The others are checked at 4 SE of their own sample.
    [("kuhn_poker", {}, 80_000), ("kuhn_poker", {"players": 3}, 20_000), ("leduc_poker", {}, 40_000)],
    ids=["kuhn2", "kuhn3", "leduc"],
)
def test_uniform_random_play_matches_exact_value(name, params, episodes):
    game = load_game(name, params)
    exact = _uniform_value(game)
    result = _random_play(OpenSpielAECEnv(game), episodes, seed=2024)
    seen = result["seen"]
    # What reached the agents through last() is exactly what the game paid, episode by episode.
    np.testing.assert_array_equal(seen, result["returns"])
    # Shimmy 2.0.1 counted chance moves against max_game_length and ended Kuhn after one action.
    assert result["moves"].min() >= 2
    mean = seen.mean(axis=0)
    standard_error = seen.std(axis=0, ddof=1) / np.sqrt(episodes)
    assert np.all(np.abs(mean - exact) < 4 * standard_error), (mean, exact, standard_error)
    # 4 SE must stay small enough to tell the players apart (a swap of seats would be caught).
    assert np.all(4 * standard_error < np.abs(exact - exact[::-1]).max())
    if name == "kuhn_poker" and game.num_players() == 2:
        assert exact[0] == pytest.approx(0.125)  # OpenSpiel's own value for uniform vs uniform
        assert abs(mean[0] - exact[0]) < 0.02


def test_kuhn_deals_are_uniform():
    env = OpenSpielAECEnv(load_game("kuhn_poker", {}))
    env.reset(seed=7)
    deals = []
    for _ in range(6000):
        env.reset()
        deals.append(tuple(env.state.history()[:2]))
    counts = np.array([deals.count(d) for d in [(a, b) for a in range(3) for b in range(3) if a != b]])
    assert counts.sum() == 6000  # no other deal occurs
    # Each of the 6 deals has probability 1/6: binomial SE = sqrt(6000 * 1/6 * 5/6) ~ 28.9.
    assert np.all(np.abs(counts - 1000) < 4 * 28.9), counts


# --- rewards ------------------------------------------------------------------------------------------


def test_reward_reaches_the_waiting_agent():
    env = OpenSpielAECEnv(load_game("kuhn_poker", {}))
    env.reset(seed=0)
    assert env.agent_selection == "player_0"
    env.step(1)  # player 0 bets
    assert env.agent_selection == "player_1"
    env.step(0)  # player 1 folds: the game ends on player 1's move
    assert env.state.is_terminal() and env.state.returns() == [1.0, -1.0]
    assert all(env.terminations.values()) and not any(env.truncations.values())
    assert env.rewards == {"player_0": 1.0, "player_1": -1.0}
    finals = {}
    while env.agents:
        agent = env.agent_selection
        obs, reward, terminated, truncated, _ = env.last()
        assert terminated and not truncated
        finals[agent] = reward
        env.step(None)
    # player 0 was waiting when its +1 arrived; it sees it at its final (dead) step.
    assert finals == {"player_0": 1.0, "player_1": -1.0}
    with pytest.raises(ValueError, match="reset"):
        env.step(None)


def test_intermediate_rewards_accumulate_to_returns_in_hanabi():
    # hanabi pays +1 per card played, on either player's turn, and takes the score back when
    # the last life is lost: a game whose rewards arrive while the other agent waits.
    env = OpenSpielAECEnv(load_game("hanabi", {}))
    rng = np.random.default_rng(1)
    waited_rewards = 0
    for episode in range(20):
        env.reset(seed=episode)
        seen = dict.fromkeys(env.possible_agents, 0.0)
        while env.agents:
            agent = env.agent_selection
            obs, reward, terminated, _, _ = env.last()
            seen[agent] += reward
            if terminated:
                returns = env.state.returns()
                env.step(None)
            else:
                waited_rewards += reward != 0
                env.step(int(rng.choice(np.flatnonzero(obs["action_mask"]))))
        assert [seen[a] for a in env.possible_agents] == returns
    assert waited_rewards > 0, "some reward must have been delivered at a later turn"


def test_repeated_rps_rewards_each_round():
    env = OpenSpielParallelEnv(load_game("repeated_game", {"stage_game": "matrix_rps", "num_repetitions": 3}))
    env.reset(seed=0)
    total = np.zeros(2)
    for round_ in range(3):
        _, rewards, terms, truncs, _ = env.step({"player_0": 0, "player_1": 1})  # rock vs paper
        assert rewards == {"player_0": -1.0, "player_1": 1.0}
        assert all(terms.values()) == (round_ == 2) and not any(truncs.values())
        total += [rewards["player_0"], rewards["player_1"]]
    assert env.agents == []
    np.testing.assert_array_equal(total, env.state.returns())


def test_matrix_rps_one_shot():
    env = OpenSpielParallelEnv(load_game("matrix_rps", {}))
    obs, infos = env.reset(seed=0)
    assert set(obs) == set(infos) == {"player_0", "player_1"}
    _, rewards, terms, _, _ = env.step({"player_0": 2, "player_1": 1})  # scissors beat paper
    assert rewards == {"player_0": 1.0, "player_1": -1.0}
    assert terms == {"player_0": True, "player_1": True}
    with pytest.raises(ValueError, match="reset"):
        env.step({"player_0": 0, "player_1": 0})


def test_goofspiel_episode_pays_returns():
    env = OpenSpielParallelEnv(load_game("goofspiel", {"num_cards": 4}))
    rng = np.random.default_rng(0)
    for episode in range(30):
        obs, _ = env.reset(seed=episode)
        total = dict.fromkeys(env.possible_agents, 0.0)
        steps = 0
        while env.agents:
            actions = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
            obs, rewards, terms, _, _ = env.step(actions)
            steps += 1
            for agent, reward in rewards.items():
                total[agent] += reward
        # 4 cards, 3 bids: OpenSpiel plays the last card of each hand automatically.
        assert steps == 3
        assert [total[a] for a in env.possible_agents] == env.state.returns()
        assert sorted(env.state.returns()) in ([-1.0, 1.0], [0.0, 0.0])  # win_loss returns


# --- bad input ----------------------------------------------------------------------------------------


def test_unknown_game_name_suggests_close_matches():
    with pytest.raises(UnknownGameError, match="kuhn_poker"):
        load_game("kuhn_pokr", {})
    with pytest.raises(UnknownGameError):
        OpenSpielAECEnv("no_such_game_at_all")


def test_parameters_are_converted_to_their_defaults_types():
    game = load_game("kuhn_poker", {"players": "3"})  # as the CLI hands it over
    assert game.num_players() == 3
    assert load_game("kuhn_poker", {"players": 3}) is game  # cached: pyspiel games are immutable
    assert load_game("kuhn_poker(players=3)") is game
    leduc = load_game("leduc_poker", {"suit_isomorphism": "true", "players": np.int64(2)})
    assert leduc.get_parameters()["suit_isomorphism"] is True
    assert load_game("leduc_poker", {"suit_isomorphism": 1}).get_parameters()["suit_isomorphism"] is True
    assert load_game("go", {"komi": 6, "board_size": "5"}).get_parameters()["komi"] == 6.0
    goofspiel = load_game("goofspiel", {"num_cards": 4, "points_order": "descending"})
    assert goofspiel.get_parameters()["points_order"] == "descending"
    nested = load_game("turn_based_simultaneous_game", {"game": "goofspiel(num_cards=3)"})
    assert nested.num_distinct_actions() == 3


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"playrs": 3}, "valid parameters: players"),
        ({"players": "three"}, "must be int"),
        ({"players": 2.5}, "must be int"),
        ({"players": True}, "must be int"),
        ({"players": 20}, "2 to 10 players"),
    ],
)
def test_bad_parameters_raise_game_option_error(params, message):
    with pytest.raises(GameOptionError, match=message):
        load_game("kuhn_poker", params)


def test_other_bad_parameter_values():
    with pytest.raises(GameOptionError, match="must be bool"):
        load_game("leduc_poker", {"suit_isomorphism": "maybe"})
    with pytest.raises(GameOptionError, match="must be float"):
        load_game("go", {"komi": "lots"})
    with pytest.raises(GameOptionError, match="'points_order' of OpenSpiel game 'goofspiel' must be one of random, descending"):
        load_game("goofspiel", {"points_order": "sideways"})


@pytest.mark.parametrize(
    "name, params, message",
    [
        ("connect_four", {"rows": 0}, "'rows' of OpenSpiel game 'connect_four' is a count and must be >= 1, got 0"),
        ("connect_four", {"columns": "1000"}, "'columns' of OpenSpiel game 'connect_four' must be <= 100, got 1000"),
        ("goofspiel", {"num_cards": 0}, "'num_cards' of OpenSpiel game 'goofspiel' is a count"),
        ("goofspiel", {"num_cards": 4, "num_turns": 5}, r"'num_turns' .* must be -1 \(all cards\) or in \[1, num_cards=4\], got 5"),
        ("liars_dice", {"numdice": 0}, "'numdice' of OpenSpiel game 'liars_dice' is a count"),
        ("liars_dice", {"bidding_rule": "zz"}, "must be one of reset-face, reset-quantity"),
        ("leduc_poker", {"starting_player": 2}, r"'starting_player' .* must be in \[0, 1\], got 2"),
        ("kuhn_poker", {"players": "abc"}, "must be int, got 'abc'"),
    ],
)
def test_counts_and_choices_are_checked_before_openspiel(capfd, name, params, message):
    """Values OpenSpiel would assert on, crash on or print about are refused first, silently."""
    with pytest.raises(GameOptionError, match=message):
        load_game(name, params)
    assert capfd.readouterr().err == ""


def test_the_bounds_keep_playable_games():
    """Small and default-sized boards stay loadable: the bounds refuse only what cannot be played."""
    assert load_game("connect_four", {"rows": 1, "columns": 1}).num_distinct_actions() == 1
    assert load_game("goofspiel", {"num_cards": 4, "num_turns": -1}).num_players() == 2
    assert str(load_game("goofspiel", {"num_cards": 4, "num_turns": 2})) == "goofspiel(num_cards=4,num_turns=2)"


def test_wrong_env_kind_and_render_mode_are_refused():
    with pytest.raises(GameOptionError, match="OpenSpielParallelEnv"):
        OpenSpielAECEnv(load_game("goofspiel", {"num_cards": 4}))
    with pytest.raises(GameOptionError, match="render_mode"):
        OpenSpielAECEnv("kuhn_poker", render_mode="rgb_array")


def test_illegal_and_malformed_actions_raise():
    env = OpenSpielAECEnv(load_game("tic_tac_toe", {}))
    env.reset(seed=0)
    env.step(4)
    with pytest.raises(ValueError, match="illegal action 4"):
        env.step(4)  # the centre is taken
    with pytest.raises(ValueError, match="illegal action 9"):
        env.step(9)  # pyspiel itself would not check this
    with pytest.raises(ValueError, match="integer"):
        env.step(1.0)
    with pytest.raises(ValueError, match="integer"):
        env.step(None)
    env.step(np.int32(0))  # numpy integers are fine
    assert env.state.history() == [4, 0]
    parallel = OpenSpielParallelEnv(load_game("goofspiel", {"num_cards": 4}))
    parallel.reset(seed=0)
    with pytest.raises(ValueError, match="missing action for player_1"):
        parallel.step({"player_0": 0})
    parallel.step({"player_0": 0, "player_1": 0})
    with pytest.raises(ValueError, match="illegal action 0"):
        parallel.step({"player_0": 0, "player_1": 1})  # card 0 has been played


def test_env_attributes_and_rendering():
    env = OpenSpielAECEnv("kuhn_poker", render_mode="ansi")
    assert env.metadata["name"] == "openspiel_kuhn_poker" and env.metadata["is_parallelizable"] is False
    assert env.possible_agents == [agent_name(0), agent_name(1)] == ["player_0", "player_1"]
    assert isinstance(env.game, pyspiel.Game) and isinstance(env.state, pyspiel.State)
    assert env.observation_space("player_0") is not env.observation_space("player_1")
    assert env.action_space("player_0").n == 2
    env.reset(seed=1)
    assert env.render() == str(env.state)
    with pytest.warns(UserWarning, match="render_mode"):
        assert OpenSpielAECEnv("kuhn_poker").render() is None  # render_mode=None is accepted
    parallel = OpenSpielParallelEnv("matrix_rps")
    assert parallel.metadata["name"] == "openspiel_matrix_rps" and parallel.metadata["is_parallelizable"] is True


def test_catalog_builds_openspiel_games():
    env = games.make("openspiel/kuhn_poker?players=3")
    goofspiel = games.make("openspiel/goofspiel")
    assert isinstance(env, OpenSpielAECEnv) and env.num_agents == 3
    assert isinstance(goofspiel, OpenSpielParallelEnv) and goofspiel.game.num_distinct_actions() == 4
