"""games.gym_env: gymnasium envs as one-agent ParallelEnvs (spaces, flags, seeding, errors)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo.test import parallel_api_test, parallel_seed_test
from pettingzoo.utils.env import ParallelEnv

import games
from games.errors import GameError, GameOptionError, UnknownGameError
from games.gym_env import AGENT, GymParallelEnv

GYM_IDS = [
    "gym/CartPole-v1",
    "gym/Pendulum-v1",
    "gym/CliffWalking-v1",
    "gym/FrozenLake-v1",
    "gym/MountainCarContinuous-v0",
    "gym/Acrobot-v1",
]


@pytest.mark.parametrize("game_id", GYM_IDS)
def test_registered_gym_envs_pass_the_parallel_api_test(game_id: str) -> None:
    env = games.make(game_id)
    assert isinstance(env, ParallelEnv) and env.possible_agents == [AGENT]
    assert games.spec(game_id).players() == 1
    parallel_api_test(env, num_cycles=50)
    parallel_seed_test(lambda: games.make(game_id), num_cycles=20)


def test_spaces_are_gymnasiums_own_objects() -> None:
    cart = games.make("gym/CartPole-v1")
    assert isinstance(cart.action_space(AGENT), spaces.Discrete) and cart.action_space(AGENT).n == 2
    assert isinstance(cart.observation_space(AGENT), spaces.Box) and cart.observation_space(AGENT).shape == (4,)
    assert cart.action_space(AGENT) is cart.env.action_space
    pendulum = games.make("gym/Pendulum-v1")
    assert isinstance(pendulum.action_space(AGENT), spaces.Box) and pendulum.action_space(AGENT).shape == (1,)
    cliff = games.make("gym/CliffWalking-v1")
    assert cliff.observation_space(AGENT) == spaces.Discrete(48)
    observations, _ = cliff.reset(seed=0)
    assert observations[AGENT] == 36  # the start cell (3, 0)


def test_time_limit_is_truncation_not_termination() -> None:
    env = games.make("gym/Pendulum-v1", max_episode_steps=3)
    env.reset(seed=0)
    flags = []
    for _ in range(3):
        _, rewards, terminated, truncated, _ = env.step({AGENT: np.zeros(1, dtype=np.float32)})
        flags.append((terminated[AGENT], truncated[AGENT]))
        assert rewards[AGENT] <= 0.0  # Pendulum's cost is never positive
    assert flags == [(False, False), (False, False), (False, True)]
    assert env.agents == []
    with pytest.raises(GameError, match="reset"):
        env.step({AGENT: np.zeros(1, dtype=np.float32)})


def test_reaching_a_hole_is_termination_not_truncation() -> None:
    env = games.make("gym/FrozenLake-v1", is_slippery=False)
    env.reset(seed=0)
    # 4x4 map, start (0,0), hole at (1,1): right to (0,1), then down into it (0 left, 1 down, 2 right, 3 up).
    env.step({AGENT: 2})
    observations, rewards, terminated, truncated, _ = env.step({AGENT: 1})
    assert observations[AGENT] == 5 and rewards[AGENT] == 0.0
    assert terminated[AGENT] is True and truncated[AGENT] is False


def test_cliffwalking_default_time_limit_is_500_and_overridable() -> None:
    assert games.spec("gym/CliffWalking-v1").resolve_options({})["max_episode_steps"] == 500
    env = games.make("gym/CliffWalking-v1", max_episode_steps=2)
    env.reset(seed=0)
    env.step({AGENT: 0})
    _, _, terminated, truncated, _ = env.step({AGENT: 0})
    assert (terminated[AGENT], truncated[AGENT]) == (False, True)


def test_same_seed_same_episode_different_seed_different_start() -> None:
    a, b = games.make("gym/CartPole-v1"), games.make("gym/CartPole-v1")
    obs_a, _ = a.reset(seed=11)
    obs_b, _ = b.reset(seed=11)
    np.testing.assert_array_equal(obs_a[AGENT], obs_b[AGENT])
    for action in [0, 1, 1, 0]:
        np.testing.assert_array_equal(a.step({AGENT: action})[0][AGENT], b.step({AGENT: action})[0][AGENT])
    obs_c, _ = a.reset(seed=12)
    assert not np.array_equal(obs_a[AGENT], obs_c[AGENT])


def test_wrapping_an_existing_gymnasium_env() -> None:
    env = GymParallelEnv(gymnasium.make("CartPole-v1"), max_episode_steps=2)
    env.reset(seed=0)
    env.step({AGENT: 0})
    assert env.step({AGENT: 0})[3][AGENT] is True


def test_bad_options_raise_typed_errors() -> None:
    with pytest.raises(GameOptionError, match="max_episode_steps"):
        games.make("gym/CartPole-v1", max_episode_steps=0)
    with pytest.raises(GameOptionError, match="no option"):
        games.make("gym/CartPole-v1", is_slippery=True)
    with pytest.raises(UnknownGameError, match="gymnasium cannot make"):
        GymParallelEnv("NoSuchEnv-v9")
    with pytest.raises(GameOptionError, match="gymnasium id or gymnasium.Env"):
        GymParallelEnv(42)
