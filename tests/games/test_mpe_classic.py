"""MPE (mpe2) and PettingZoo classic games through marl's factories and registry."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

import games
from games.classic import CLASSIC_GAMES, make_classic
from games.errors import GameOptionError, UnknownGameError
from games.mpe import MPE_SCENARIOS, make_mpe

ROOT = Path(__file__).resolve().parents[2]

# A non-default option set per scenario, with the number of agents it must give.
NON_DEFAULT = {
    "simple": ({"max_cycles": 5}, 1),
    "simple_spread": ({"N": 5}, 5),
    "simple_adversary": ({"N": 3}, 4),
    "simple_tag": ({"num_good": 2, "num_adversaries": 2}, 4),
    "simple_speaker_listener": ({"continuous_actions": True}, 2),
    "simple_reference": ({"local_ratio": 0.2}, 2),
    "simple_push": ({"dynamic_rescaling": False}, 2),
    "simple_crypto": ({"max_cycles": 7}, 3),
    "simple_world_comm": ({"num_good": 3, "num_adversaries": 2}, 5),
}
DEFAULT_PLAYERS = {
    "simple": 1,
    "simple_spread": 3,
    "simple_adversary": 3,
    "simple_tag": 4,
    "simple_speaker_listener": 2,
    "simple_reference": 2,
    "simple_push": 2,
    "simple_crypto": 3,
    "simple_world_comm": 6,
}


def test_listing_imports_neither_mpe2_nor_pettingzoo():
    code = (
        "import sys, games.mpe, games.classic, games.registry as r; r.list_games(); "
        "print(sorted(m for m in ('mpe2', 'pettingzoo', 'pygame') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_tables_are_complete_and_consistent():
    assert set(MPE_SCENARIOS) == set(DEFAULT_PLAYERS)
    assert set(CLASSIC_GAMES) == {"connect_four", "tictactoe", "go", "rps"}
    for table in (MPE_SCENARIOS, CLASSIC_GAMES):
        for meta in table.values():
            assert set(meta) == {"description", "api", "kind", "options", "players"}
            assert meta["kind"] in ("cooperative", "general-sum", "zero-sum")
            assert "render_mode" not in meta["options"] and "benchmark_data" not in meta["options"]
    kinds = {name: meta["kind"] for name, meta in MPE_SCENARIOS.items()}
    assert {n for n, k in kinds.items() if k == "cooperative"} == {
        "simple",
        "simple_spread",
        "simple_speaker_listener",
        "simple_reference",
    }


@pytest.mark.parametrize("name", sorted(MPE_SCENARIOS))
def test_mpe_options_are_exactly_the_mpe2_constructor_options(name):
    import importlib
    import inspect

    module = "simple_speaker_listener_v4" if name == "simple_speaker_listener" else f"{name}_v3"
    signature = inspect.signature(importlib.import_module(f"mpe2.{module}").raw_env.__init__)
    expected = {
        key: param.default
        for key, param in signature.parameters.items()
        if key not in ("self", "render_mode", "benchmark_data")
    }
    assert MPE_SCENARIOS[name]["options"] == expected


@pytest.mark.parametrize("name", sorted(MPE_SCENARIOS))
def test_mpe_scenario_contract(name):
    env = make_mpe(name, {})
    assert isinstance(env, ParallelEnv)
    assert len(env.possible_agents) == DEFAULT_PLAYERS[name]
    assert MPE_SCENARIOS[name]["players"](dict(MPE_SCENARIOS[name]["options"])) == DEFAULT_PLAYERS[name]
    parallel_api_test(env, num_cycles=30)
    parallel_seed_test(lambda: make_mpe(name, {}), num_cycles=10)

    options, players = NON_DEFAULT[name]
    other = games.make(f"mpe/{name}", **options)
    assert len(other.possible_agents) == players
    assert games.spec(f"mpe/{name}").players(**options) == players


@pytest.mark.parametrize("name", ["simple_spread", "simple_tag", "simple_speaker_listener"])
def test_mpe_same_seed_same_trajectory(name):
    def trace(seed):
        env = make_mpe(name, {})
        obs, _ = env.reset(seed=seed)
        out = [np.concatenate([obs[a] for a in env.possible_agents])]
        for step in range(5):
            actions = {
                agent: (step + i) % env.action_space(agent).n for i, agent in enumerate(env.agents)
            }
            obs, *_ = env.step(actions)
            out.append(np.concatenate([obs[a] for a in env.possible_agents]))
        return np.stack(out)

    np.testing.assert_array_equal(trace(3), trace(3))
    assert not np.allclose(trace(3)[0], trace(4)[0])


def test_simple_spread_options_pass_through():
    env = games.make("mpe/simple_spread?N=4&local_ratio=0.25")
    assert env.possible_agents == [f"agent_{i}" for i in range(4)]
    assert env.unwrapped.local_ratio == 0.25
    # N agents and N landmarks: the observation grows as 4 + 2N + 2(N-1) + 2(N-1).
    assert env.observation_space("agent_0").shape == (4 + 8 + 6 + 6,)


@pytest.mark.parametrize("name", ["simple_spread", "simple_world_comm"])
def test_mpe_episode_ends_by_truncation_at_max_cycles(name):
    env = make_mpe(name, {"max_cycles": 10})
    env.reset(seed=0)
    for agent in env.possible_agents:
        env.action_space(agent).seed(1)
    steps = 0
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        _, _, terminations, truncations, _ = env.step(actions)
        steps += 1
        assert not any(terminations.values())
        assert all(truncations.values()) == (steps == 10)
    assert steps == 10


def test_mpe_continuous_actions_take_float32():
    env = make_mpe("simple_spread", {"continuous_actions": True})
    space = env.action_space("agent_0")
    assert space.dtype == np.float32 and space.shape == (5,)
    obs, _ = env.reset(seed=0)
    actions = {agent: np.full(5, 0.5, dtype=np.float32) for agent in env.agents}
    obs, rewards, *_ = env.step(actions)
    assert set(rewards) == set(env.possible_agents)
    assert all(np.isfinite(v) for v in rewards.values())


def test_mpe_neighbour_options_accept_none_spelled_in_a_query():
    env = games.make("mpe/simple_spread?num_agent_neighbors=none&num_landmark_neighbors=1")
    full = make_mpe("simple_spread", {})
    # One landmark instead of three: 4 fewer observation entries.
    assert env.observation_space("agent_0").shape[0] == full.observation_space("agent_0").shape[0] - 4


@pytest.mark.parametrize(
    "name, options",
    [
        ("simple_spread", {"N": 0}),
        ("simple_spread", {"local_ratio": 1.5}),
        ("simple_spread", {"N": 2.0}),
        ("simple_spread", {"num_agent_neighbors": 0}),
        ("simple_spread", {"num_agent_neighbors": "two"}),
        ("simple_spread", {"continuous_actions": 1}),
        ("simple_spread", {"max_cycles": 0}),
        ("simple_tag", {"num_adversaries": 0}),
        ("simple_world_comm", {"num_food": 0}),
        ("simple", {"N": 3}),
    ],
)
def test_mpe_bad_options_raise_game_option_error(name, options):
    with pytest.raises(GameOptionError):
        make_mpe(name, options)


def test_unknown_names_raise_unknown_game_error():
    with pytest.raises(UnknownGameError):
        make_mpe("simple_sprad", {})
    with pytest.raises(UnknownGameError):
        make_classic("chess", {})
    with pytest.raises(UnknownGameError):
        games.make("mpe/simple_sprad")


# --- classic -------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["connect_four", "tictactoe", "go"])
def test_classic_turn_based_contract(name):
    env = make_classic(name, {})
    assert isinstance(env.unwrapped, AECEnv) and CLASSIC_GAMES[name]["api"] == "aec"
    assert len(env.possible_agents) == CLASSIC_GAMES[name]["players"]({}) == 2
    api_test(env, num_cycles=30)
    seed_test(lambda: make_classic(name, {}), num_cycles=30)
    env.reset(seed=0)
    observation = env.observe(env.agent_selection)
    assert "action_mask" in observation


def test_rps_is_parallel_and_takes_its_options():
    env = make_classic("rps", {})
    assert isinstance(env, ParallelEnv) and CLASSIC_GAMES["rps"]["api"] == "parallel"
    parallel_api_test(env, num_cycles=30)
    parallel_seed_test(lambda: make_classic("rps", {}), num_cycles=30)

    env = games.make("classic/rps?num_actions=5&max_cycles=4")
    assert env.action_space("player_0").n == 5
    env.reset(seed=0)
    steps = 0
    while env.agents:
        # Paper (1) beats rock (0): player_0 wins every round.
        _, rewards, terminations, truncations, _ = env.step({"player_0": 1, "player_1": 0})
        steps += 1
        assert rewards == {"player_0": 1, "player_1": -1}
    assert steps == 4 and all(truncations.values())


def test_go_board_size_and_isolation_between_sizes():
    big = make_classic("go", {"board_size": 9})
    assert big.action_space("black_0").n == 9 * 9 + 1
    big.reset(seed=0)
    small = games.make("classic/go?board_size=5&komi=0.5")
    small.reset(seed=0)
    # pettingzoo keeps the board size in module globals; the 9x9 env must still work.
    big.step(60)
    assert big.observe("white_0")["observation"].shape == (9, 9, 17)
    assert big.observe("white_0")["action_mask"][60] == 0
    small.step(3)
    assert small.observe("white_0")["action_mask"].shape == (26,)


@pytest.mark.parametrize(
    "name, options",
    [
        ("rps", {"num_actions": 4}),
        ("rps", {"num_actions": 1}),
        ("rps", {"max_cycles": 0}),
        ("go", {"board_size": 1}),
        ("go", {"komi": float("nan")}),
        ("tictactoe", {"board_size": 3}),
    ],
)
def test_classic_bad_options_raise_game_option_error(name, options):
    with pytest.raises(GameOptionError):
        make_classic(name, options)


@pytest.mark.parametrize("name", sorted(CLASSIC_GAMES))
def test_classic_registry_spec_matches_the_env(name):
    spec = games.spec(f"classic/{name}")
    env = games.make(f"classic/{name}")
    assert spec.players() == len(env.possible_agents)
    assert spec.kind == "zero-sum"
    assert spec.simultaneous == isinstance(env, ParallelEnv)
