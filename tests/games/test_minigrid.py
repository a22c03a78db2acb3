"""games.minigrid_env: MiniGrid tasks as gym/ games (the flat view, rewards, truncation, seeding, the missing extra)."""

from __future__ import annotations

import sys

import gymnasium
import numpy as np
import pytest

import games
from games.errors import GameError, GameOptionError

AGENT = "agent_0"
MINIGRID_IDS = [s.id for s in games.list_games() if s.id.startswith("gym/MiniGrid-")]
LEFT, RIGHT, FORWARD = 0, 1, 2  # minigrid's Actions


@pytest.fixture
def minigrid():
    return pytest.importorskip("minigrid")


def test_the_tasks_are_registered_in_the_gym_family_without_importing_minigrid() -> None:
    assert {"gym/MiniGrid-DoorKey-5x5-v0", "gym/MiniGrid-DoorKey-6x6-v0", "gym/MiniGrid-Empty-5x5-v0",
            "gym/MiniGrid-MultiRoom-N2-S4-v0"} <= set(MINIGRID_IDS)
    spec = games.spec("gym/MiniGrid-DoorKey-5x5-v0")
    assert spec.players() == 1 and spec.simultaneous and spec.options == {"max_steps": 250}


def test_without_minigrid_building_a_task_is_one_line_naming_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "minigrid", None)  # what find_spec and import see when it is not installed
    with pytest.raises(GameError) as caught:
        games.make("gym/MiniGrid-DoorKey-5x5-v0")
    message = str(caught.value)
    assert "\n" not in message and "pip install 'marl[minigrid]'" in message and "3.2.0" in message


@pytest.mark.parametrize("game_id", MINIGRID_IDS)
def test_observation_is_the_flat_scaled_view(minigrid, game_id: str) -> None:
    env = games.make(game_id)
    space = env.observation_space(AGENT)
    assert space == gymnasium.spaces.Box(0.0, 1.0, shape=(147,), dtype=np.float32)
    assert env.action_space(AGENT) == gymnasium.spaces.Discrete(7)
    # The same task made by gymnasium, same seed and actions: the view is minigrid's image, as
    # (channel, row, column), each channel over its largest index.
    raw = gymnasium.make(game_id.removeprefix("gym/"))
    obs, _ = env.reset(seed=11)
    raw_obs, _ = raw.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(30):
        image = raw_obs["image"].transpose(2, 1, 0).astype(np.float32) / np.array([10, 5, 2], np.float32)[:, None, None]
        np.testing.assert_allclose(obs[AGENT], image.reshape(-1), rtol=0, atol=1e-7)
        assert obs[AGENT].dtype == np.float32 and space.contains(obs[AGENT])
        action = int(rng.integers(7))
        obs, _, terminated, truncated, _ = env.step({AGENT: action})
        raw_obs, _, raw_terminated, raw_truncated, _ = raw.step(action)
        assert (terminated[AGENT], truncated[AGENT]) == (raw_terminated, raw_truncated)
        if not env.agents:
            break


def test_empty_room_shortest_path_pays_minigrids_reward(minigrid) -> None:
    env = games.make("gym/MiniGrid-Empty-5x5-v0")
    obs, _ = env.reset(seed=0)
    objects = obs[AGENT].reshape(3, 7, 7)[0] * 10  # the agent at row 6, column 3, facing row 0
    assert objects[4, 5] == 8  # the goal: two cells ahead, two to the right
    total = 0.0
    for action in (FORWARD, FORWARD, RIGHT, FORWARD, FORWARD):
        obs, rewards, terminated, truncated, _ = env.step({AGENT: action})
        total += rewards[AGENT]
    assert terminated[AGENT] and not truncated[AGENT] and not env.agents
    assert total == pytest.approx(1.0 - 0.9 * 5 / 100)


def test_max_steps_is_a_truncation(minigrid) -> None:
    env = games.make("gym/MiniGrid-Empty-5x5-v0?max_steps=3")
    env.reset(seed=0)
    for _ in range(3):
        _, rewards, terminated, truncated, _ = env.step({AGENT: LEFT})
    assert truncated[AGENT] and not terminated[AGENT] and rewards[AGENT] == 0.0 and not env.agents
    with pytest.raises(GameOptionError, match="max_steps"):
        games.make("gym/MiniGrid-Empty-5x5-v0", max_steps=0)


def test_doorkey_layouts_follow_the_reset_seed(minigrid) -> None:
    env = games.make("gym/MiniGrid-DoorKey-6x6-v0")
    views = [env.reset(seed=seed)[0][AGENT] for seed in (1, 2, 1)]
    np.testing.assert_array_equal(views[0], views[2])
    layouts = {env.reset(seed=seed)[0][AGENT].tobytes() for seed in range(10)}
    assert len(layouts) > 1
