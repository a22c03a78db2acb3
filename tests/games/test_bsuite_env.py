"""games.bsuite_env: bsuite's Deep Sea as a one-agent ParallelEnv (API, dynamics, rewards, seeding, options)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("bsuite")

from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from games.bsuite_env import AGENT, DeepSeaParallelEnv, make_deep_sea  # noqa: E402
from games.errors import GameError, GameOptionError  # noqa: E402


def play(env: DeepSeaParallelEnv, choose) -> tuple[float, list[tuple[int, int]], int]:
    """One episode with ``choose(row, col, right_action)``; (return, cells visited, steps)."""
    obs, _ = env.reset(seed=0)
    total, cells, steps = 0.0, [], 0
    mapping = env.action_mapping
    while env.agents:
        row, col = map(int, np.argwhere(obs[AGENT])[0])
        cells.append((row, col))
        obs, rewards, terminated, truncated, _ = env.step({AGENT: choose(row, col, mapping[row, col])})
        total += rewards[AGENT]
        steps += 1
        assert not truncated[AGENT]
    assert terminated[AGENT] and not obs[AGENT].any()  # bsuite's null observation after the last row
    return total, cells, steps


def test_deep_sea_passes_the_parallel_api_and_seed_tests() -> None:
    parallel_api_test(DeepSeaParallelEnv(size=5), num_cycles=60)
    parallel_seed_test(lambda: DeepSeaParallelEnv(size=5, deterministic=False), num_cycles=30)


def test_only_the_all_right_path_finds_the_treasure() -> None:
    env = make_deep_sea({"size": 6, "deterministic": True, "mapping_seed": 42})
    assert env.observation_space(AGENT).shape == (6, 6) and env.action_space(AGENT).n == 2
    total, cells, steps = play(env, lambda r, c, right: right)
    assert steps == 6 and cells == [(i, i) for i in range(6)]
    assert total == pytest.approx(1.0 - 0.01)  # +1 minus six moves right at 0.01 / 6 each
    total, cells, _ = play(env, lambda r, c, right: 1 - right)
    assert total == 0.0 and cells == [(i, 0) for i in range(6)]
    # One step left anywhere on the diagonal loses the treasure.
    total, _, _ = play(env, lambda r, c, right: 1 - right if r == 3 else right)
    assert total < 0.0


def test_the_action_mapping_comes_from_mapping_seed_never_from_the_reset_seed() -> None:
    env = DeepSeaParallelEnv(size=8)
    mapping = env.action_mapping
    env.reset(seed=123)
    np.testing.assert_array_equal(env.action_mapping, mapping)
    np.testing.assert_array_equal(DeepSeaParallelEnv(size=8).action_mapping, mapping)
    assert not np.array_equal(DeepSeaParallelEnv(size=8, mapping_seed=7).action_mapping, mapping)
    assert set(np.unique(mapping)) == {0, 1}  # both actions mean "right" somewhere


def test_bad_options_and_steps_are_refused() -> None:
    for options in ({"size": 1}, {"size": 2.5}, {"deterministic": "yes"}, {"mapping_seed": -1}):
        with pytest.raises(GameOptionError):
            DeepSeaParallelEnv(**options)
    env = DeepSeaParallelEnv(size=3)
    env.reset(seed=0)
    with pytest.raises(GameError, match="0 and 1"):
        env.step({AGENT: 2})
    for _ in range(3):
        env.step({AGENT: 0})
    with pytest.raises(GameError, match="episode is over"):
        env.step({AGENT: 0})
    assert DeepSeaParallelEnv(size=3, render_mode="ansi").render() is not None
