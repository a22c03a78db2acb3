"""marl.learners.her and games.bit_flipping: the task's dynamics, relabelling by hand, rows that fill the replay
without moving its clock, cut episodes, state dicts, config errors, and DQN + HER solving what DQN alone cannot."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import games
from marl.collector import VectorCollector
from marl.core import Transitions
from marl.errors import CheckpointError, ConfigError
from marl.learners.her import HERConfig, HindsightLearner, relabel_episode
from marl.learners.registry import build_learner

torch.set_num_threads(1)

AGENT = "agent_0"
DQN = dict(hidden_sizes=[64], learning_rate=1e-3, gamma=0.98, batch_size=64, learning_starts=200, train_frequency=1,
           target_update_interval=1, tau=0.05, epsilon_start=0.3, epsilon_end=0.05, epsilon_decay_steps=2000, double=True)


def bits(n: int):
    return games.make(f"goals/bit_flipping?n={n}")


def episode(obs, actions, next_obs, terminated, truncated) -> Transitions:
    n = len(actions)
    return Transitions(np.asarray(obs, np.float32), np.asarray(actions), np.full(n, -1.0, np.float32),
                       np.asarray(next_obs, np.float32), np.asarray(terminated), np.asarray(truncated))


def test_bit_flipping_flips_one_bit_a_step_and_ends_on_the_goal_or_after_n_steps() -> None:
    env = bits(3)
    obs, _ = env.reset(seed=4)
    state, goal = obs[AGENT][:3].astype(int), obs[AGENT][3:].astype(int)
    assert not np.array_equal(state, goal)
    wrong = int(np.flatnonzero(state == goal)[0]) if np.any(state == goal) else None
    for i in np.flatnonzero(state != goal)[:-1]:
        obs, reward, terminated, truncated, _ = env.step({AGENT: int(i)})
        assert reward[AGENT] == -1.0 and not terminated[AGENT]
    last = int(np.flatnonzero(obs[AGENT][:3] != obs[AGENT][3:])[0])
    obs, reward, terminated, truncated, info = env.step({AGENT: last})
    assert reward[AGENT] == 0.0 and terminated[AGENT] and info[AGENT]["is_success"] and env.agents == []
    if wrong is not None:  # flipping a bit that already matches wastes the step: truncated after 3
        env.reset(seed=4)
        for _ in range(3):
            obs, reward, terminated, truncated, _ = env.step({AGENT: wrong})
        assert truncated[AGENT] and not terminated[AGENT] and reward[AGENT] == -1.0
    with pytest.raises(Exception, match="must be an int"):
        games.make("goals/bit_flipping?n=0")


def test_relabelling_by_hand() -> None:
    # n = 2, goal 11; from 00: flip bit 0 (10), flip bit 0 again (00): truncated.
    ep = episode([[0, 0, 1, 1], [1, 0, 1, 1]], [0, 0], [[1, 0, 1, 1], [0, 0, 1, 1]], [False, False], [False, True])
    final = relabel_episode(ep, HERConfig(inner="dqn", strategy="final"), 2, np.random.default_rng(0))
    # The final achieved goal is 00: step 1 reaches it (success, terminated), step 0 does not.
    np.testing.assert_array_equal(final.obs, [[0, 0, 0, 0], [1, 0, 0, 0]])
    np.testing.assert_array_equal(final.next_obs[:, 2:], [[0, 0], [0, 0]])
    np.testing.assert_array_equal(final.rewards, [-1.0, 0.0])
    np.testing.assert_array_equal(final.terminated, [False, True])
    np.testing.assert_array_equal(final.truncated, [False, False])
    future = relabel_episode(ep, HERConfig(inner="dqn", strategy="future", k=50), 2, np.random.default_rng(0))
    assert len(future) == 100
    # Step 1's future holds only its own outcome (00); step 0's draws 10 (success) or 00 (failure).
    np.testing.assert_array_equal(future.obs[50:, 2:], np.zeros((50, 2)))
    step0_goals = {tuple(g) for g in future.obs[:50, 2:].astype(int).tolist()}
    assert step0_goals == {(1, 0), (0, 0)}
    reached = np.all(future.obs[:50, 2:] == [1, 0], axis=1)
    np.testing.assert_array_equal(future.rewards[:50], np.where(reached, 0.0, -1.0))
    np.testing.assert_array_equal(future.actions, np.zeros(100))


def test_relabelled_rows_fill_the_replay_without_moving_the_clock() -> None:
    env = bits(4)
    learner = build_learner("her", {"inner": "dqn", "k": 3, "inner_config": DQN}, env.observation_space(AGENT),
                            env.action_space(AGENT), 0)
    collector = VectorCollector(lambda: bits(4), 2, seed=0)
    data = collector.collect_episodes({AGENT: learner.policy(True)}, 6)[AGENT]
    learner.observe(data)
    inner = learner.inner
    assert inner.num_env_steps == len(data)  # only the real steps count
    assert len(inner.buffer) == len(data) * 4  # each step once as it came and k = 3 times relabelled
    assert learner.num_relabeled == 3 * len(data) and learner._episodes == {}


@pytest.mark.parametrize("inner", ["ddpg", "td3", "sac"])
def test_continuous_learners_take_relabelled_rows_without_moving_their_clock(inner) -> None:
    import games

    env = games.make("goals/point_reach")
    learner = build_learner("her", {"inner": inner, "k": 2, "tolerance": 0.05,
                                    "inner_config": {"learning_starts": 10_000, "batch_size": 8}},
                            env.observation_space(AGENT), env.action_space(AGENT), 0)
    collector = VectorCollector(lambda: games.make("goals/point_reach"), 2, seed=0)
    data = collector.collect_episodes({AGENT: learner.policy(True)}, 4)[AGENT]
    learner.observe(data)
    replay = learner.inner.replay
    assert replay.env_steps == len(data) and replay.warming_up  # only the real steps count
    assert len(replay.buffer) == 3 * len(data)  # each step as it came and k = 2 times relabelled
    assert learner.update() == {}  # still warming up: relabelled rows earned no gradient step


def test_a_cut_episode_is_relabelled_and_the_state_dict_keeps_episodes_in_flight(batch) -> None:
    env = bits(2)
    config = {"inner": "dqn", "strategy": "final", "inner_config": DQN}
    learner = build_learner("her", config, env.observation_space(AGENT), env.action_space(AGENT), 0)
    learner.observe(batch([[0, 0, 1, 1]], [0], [-1.0], [[1, 0, 1, 1]], env=[0], episode=[7]))
    assert learner.num_relabeled == 0 and len(learner._episodes) == 1
    restored = build_learner("her", config, env.observation_space(AGENT), env.action_space(AGENT), 5)
    restored.load_state_dict(learner.state_dict())
    for one in (learner, restored):
        one.observe(batch([[0, 1, 0, 0]], [1], [-1.0], [[0, 0, 0, 0]], env=[0], episode=[8]))  # episode 7 was cut
        assert one.num_relabeled == 1 and len(one.inner.buffer) == 3
    assert learner.rng.random() == restored.rng.random()
    with pytest.raises(CheckpointError, match="wraps"):
        build_learner("her", {"inner": "twin_dqn"}, env.observation_space(AGENT), env.action_space(AGENT),
                      0).load_state_dict(learner.state_dict())


def test_config_errors_name_the_key() -> None:
    env = bits(3)
    spaces_ = env.observation_space(AGENT), env.action_space(AGENT)
    with pytest.raises(ConfigError, match="her.strategy"):
        HERConfig(inner="dqn", strategy="past")
    with pytest.raises(ConfigError, match="cannot take relabelled rows"):
        HindsightLearner(HERConfig(inner="ppo"), *spaces_, 0)
    with pytest.raises(ConfigError, match="her.goal_size"):
        HindsightLearner(HERConfig(inner="dqn", goal_size=4), *spaces_, 0)
    learner = HindsightLearner(HERConfig(inner="dqn", inner_config={"n_step": 3}), *spaces_, 0)
    with pytest.raises(ConfigError, match="n_step 1"):
        learner.observe(VectorCollector(lambda: bits(3), 1, seed=0).collect_episodes({AGENT: learner.policy(True)}, 1)[AGENT])


def success_rate(learner, n: int) -> float:
    evaluation = VectorCollector(lambda: bits(n), 8, seed=999)
    evaluation.collect_episodes({AGENT: learner.policy(False)}, 200)
    return float(np.mean(np.asarray(evaluation.episode_stats().returns[AGENT]) > -n))  # a failure pays -n


def train(name: str, config: dict, n: int, steps: int):
    env = bits(n)
    learner = build_learner(name, config, env.observation_space(AGENT), env.action_space(AGENT), 0)
    collector = VectorCollector(lambda: bits(n), 4, seed=0)
    for _ in range(steps // 4):
        learner.observe(collector.collect({AGENT: learner.policy(True)}, 1)[AGENT])
        learner.update()
    return learner


def test_dqn_with_her_flips_8_bits_where_dqn_alone_never_succeeds() -> None:
    assert success_rate(train("her", {"inner": "dqn", "inner_config": DQN}, 8, 4000), 8) >= 0.9  # measured: 1.0
    assert success_rate(train("dqn", DQN, 8, 4000), 8) <= 0.1  # measured: 0.0
