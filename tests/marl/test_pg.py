"""marl.learners.pg: REINFORCE with baseline (A13.166, A13.170) and A2C (A13.174) — losses by hand,
episodes and stale data, state dicts, seeding, and learning a bandit and CartPole."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from gymnasium import spaces

import games
from marl.checkpoint import load_checkpoint, save_checkpoint
from marl.collector import VectorCollector
from marl.core import Learner, Transitions
from marl.play import UniformRandomPolicy
from marl.errors import ConfigError
from marl.learners.pg import A2C, A2CConfig, Reinforce, ReinforceConfig, reward_to_go

torch.set_num_threads(1)

BOX1 = spaces.Box(-10.0, 10.0, (1,), np.float32)
LOG_HALF = math.log(0.5)


def linear_critic_uniform_actor(learner, weight: float, bias: float) -> None:
    """V(s) = weight · s + bias and π uniform over 2 actions (the learner must have hidden_sizes=())."""
    with torch.no_grad():
        critic, actor = learner.network.critic[0], learner.network.actor[0]
        critic.weight.fill_(weight)
        critic.bias.fill_(bias)
        actor.weight.zero_()
        actor.bias.zero_()


def cartpole_spaces():
    """CartPole's observation and action spaces."""
    env = games.make("gym/CartPole-v1")
    return env.observation_space("agent_0"), env.action_space("agent_0")


def greedy_return(learner, game: str, episodes: int, seed: int) -> float:
    """Mean return of fresh episodes played by the greedy policy."""
    collector = VectorCollector(lambda: games.make(game), episodes, seed=seed)
    collector.collect_episodes(learner.policy(explore=False), episodes)
    return float(np.mean(collector.episode_stats().returns["agent_0"]))


# --- REINFORCE -------------------------------------------------------------------------------


def test_reward_to_go_by_hand() -> None:
    # γ = 0.5, rewards 1, 2, 3, bootstrap 4: R2 = 3 + 2 = 5, R1 = 2 + 2.5 = 4.5, R0 = 1 + 2.25 = 3.25.
    np.testing.assert_allclose(reward_to_go([1, 2, 3], 0.5, 4.0), [3.25, 4.5, 5.0])
    np.testing.assert_allclose(reward_to_go([1, 2, 3], 1.0), [6.0, 5.0, 3.0])


@pytest.fixture
def episodes(batch) -> Transitions:
    """Two complete episodes and one in progress, over two streams."""
    # Episode A (env 0, id 0): s=1 -> 2 (r 1), s=2 -> 3 (r 1, terminated).
    # Episode B (env 1, id 1): s=0 -> 1 (r 2, truncated by a time limit).
    # Episode C (env 0, id 2): s=1 -> 2 (r 5), still in progress.
    return batch(
        obs=[1, 0, 2, 1], actions=[0, 1, 1, 0], rewards=[1, 2, 1, 5], next_obs=[2, 1, 3, 2],
        terminated=[0, 0, 1, 0], truncated=[0, 1, 0, 0], env=[0, 1, 0, 0], episode=[0, 1, 0, 2],
    )


@pytest.mark.parametrize(
    "overrides, policy_sum, value_loss",
    [
        # R: A 1.5, 1 (V 3, 5); B 2 + .5·V(1) = 3.5 (V 1). Â·γ^t: -1.5·1 + -4·.5 + 2.5·1 = -1.
        ({}, -1.0, (1.5**2 + 4.0**2 + 2.5**2) / 3),
        # Without the γ^t weights: -1.5 - 4 + 2.5 = -3.
        ({"discount_weighting": False}, -3.0, (1.5**2 + 4.0**2 + 2.5**2) / 3),
        # A truncation treated as the end: R_B = 2, Â_B = 1.
        ({"bootstrap_truncated": False}, -1.5 - 2.0 + 1.0, (1.5**2 + 4.0**2 + 1.0**2) / 3),
    ],
)
def test_reinforce_loss_by_hand_on_complete_episodes_only(overrides, policy_sum, value_loss, episodes) -> None:
    config = ReinforceConfig(num_episodes=2, gamma=0.5, hidden_sizes=(), **overrides)
    learner = Reinforce(config, BOX1, spaces.Discrete(2), seed=0)
    assert isinstance(learner, Learner)
    linear_critic_uniform_actor(learner, 2.0, 1.0)  # V(0)=1, V(1)=3, V(2)=5; log π = log ½
    data = episodes
    learner.observe(Transitions(**{**data.__dict__, "terminated": np.zeros(4, bool)}))  # A not finished yet...
    assert learner.update() == {}  # ...so only B is complete: 1 < N
    learner = Reinforce(config, BOX1, spaces.Discrete(2), seed=0)
    linear_critic_uniform_actor(learner, 2.0, 1.0)
    learner.observe(data)
    metrics = learner.update()
    # -(1/N) Σ γ^t log π (R − V) with N = 2 episodes and log π = log ½.
    assert metrics["losses/policy"] == pytest.approx(-LOG_HALF * policy_sum / 2, rel=1e-5)
    assert metrics["losses/value"] == pytest.approx(value_loss, rel=1e-5)
    assert metrics["charts/episodes"] == 2 and metrics["charts/episode_return"] == pytest.approx(2.0)
    assert metrics["charts/dropped_transitions"] == 1  # episode C's first row: begun by the old policy
    assert learner.num_transitions == 3


def test_reinforce_drops_the_rest_of_episodes_begun_before_an_update(batch, episodes) -> None:
    learner = Reinforce(ReinforceConfig(num_episodes=1, hidden_sizes=()), BOX1, spaces.Discrete(2), seed=0)
    learner.observe(episodes)
    assert learner.update()["charts/dropped_transitions"] == 1
    # Episode C continues (dropped, through its end); env 1 starts episode 3 (kept) and env 0 then episode 4 (kept).
    later = batch(
        obs=[2, 0, 3, 1], actions=[0, 0, 1, 1], rewards=[1, 1, 1, 1], next_obs=[3, 1, 4, 2],
        terminated=[0, 1, 1, 1], env=[0, 1, 0, 0], episode=[2, 3, 2, 4],
    )
    learner.observe(later)
    metrics = learner.update()
    assert metrics["charts/episodes"] == 2 and metrics["charts/dropped_transitions"] == 2
    assert learner.num_transitions == 3 + 2


def test_reinforce_state_dict_keeps_partial_episodes_and_stale_streams(tmp_path, batch, episodes) -> None:
    config = ReinforceConfig(num_episodes=2, hidden_sizes=(8,))
    original = Reinforce(config, BOX1, spaces.Discrete(2), seed=0)
    original.observe(episodes)
    original.update()  # episode C is now stale
    first = batch([2, 5], [1, 0], [1, 1], [3, 6], terminated=[0, 0], env=[0, 1], episode=[2, 5])
    original.observe(first)  # C's row dropped; episode 5 begins, in progress
    save_checkpoint(tmp_path / "r.ckpt", {"learner": original.state_dict()})
    restored = Reinforce(config, BOX1, spaces.Discrete(2), seed=7)
    restored.load_state_dict(load_checkpoint(tmp_path / "r.ckpt")[0]["learner"])
    later = batch([3, 6, 0], [0, 1, 1], [1, 2, 3], [4, 7, 1], terminated=[1, 1, 1], env=[0, 1, 0], episode=[2, 5, 6])
    for learner in (original, restored):
        learner.observe(later)
    a, b = original.update(), restored.update()
    assert a == b and a["charts/episodes"] == 2 and a["charts/dropped_transitions"] == 2
    assert all(torch.equal(x, y) for x, y in zip(original.network.parameters(), restored.network.parameters()))


def test_reinforce_learns_the_dominant_action_of_a_one_round_prisoners_dilemma() -> None:
    # Against a uniform opponent, player_0's payoffs are a two-armed bandit: cooperate 2.5, defect 5.5.
    env = games.make("matrix/prisoners_dilemma")
    config = ReinforceConfig(num_episodes=16, learning_rate=0.01)
    learner = Reinforce(config, env.observation_space("player_0"), env.action_space("player_0"), seed=0)
    opponent = UniformRandomPolicy(env.action_space("player_1"))
    collector = VectorCollector(lambda: games.make("matrix/prisoners_dilemma"), 16, seed=0)
    for _ in range(30):
        batch_ = collector.collect({"player_0": learner.policy(True), "player_1": opponent}, 1)
        learner.observe(batch_["player_0"])
        learner.update()
    assert learner.num_updates == 30
    defect = learner.policy(True).action_probabilities(np.zeros((1, 4), np.float32))[0, 1]
    assert defect > 0.95


# --- A2C -------------------------------------------------------------------------------------


@pytest.mark.parametrize("terminated, q_est", [(False, [3.25, 4.5]), (True, [1.5, 1.0])])
def test_a2c_n_step_returns_by_hand(terminated, q_est, batch) -> None:
    # One stream: s=1 -> 2 (r 1), s=2 -> 3 (r 1), then the rollout ends (bootstrap from V(3) = 7) or the episode
    # terminates. γ = .5: Q_est = 1 + .5·1 + .25·7 = 3.25 and 1 + .5·7 = 4.5; terminated: 1.5 and 1.
    config = A2CConfig(rollout_steps=2, gamma=0.5, hidden_sizes=())
    learner = A2C(config, BOX1, spaces.Discrete(2), seed=0)
    linear_critic_uniform_actor(learner, 2.0, 1.0)  # V(1) = 3, V(2) = 5
    learner.observe(batch([1, 2], [0, 1], [1, 1], [2, 3], terminated=[0, terminated], env=[0, 0], episode=[0, 0]))
    metrics = learner.update()
    advantages = np.asarray(q_est) - [3.0, 5.0]
    assert metrics["losses/value"] == pytest.approx(np.mean(advantages**2), rel=1e-5)
    assert metrics["losses/policy"] == pytest.approx(-LOG_HALF * advantages.mean(), rel=1e-5)
    assert learner.update() == {}  # the rollout was cleared


def test_a2c_is_seeded_and_its_state_dict_round_trips(tmp_path) -> None:
    obs_space, action_space = cartpole_spaces()
    config = A2CConfig(rollout_steps=60, normalize_values=True)
    collector = VectorCollector(lambda: games.make("gym/CartPole-v1"), 4, seed=0)
    original = A2C(config, obs_space, action_space, seed=3)
    twin = A2C(config, obs_space, action_space, seed=3)
    parts = [collector.collect(original.policy(True), 10)["agent_0"] for _ in range(4)]  # 40 rows each
    for learner in (original, twin):
        learner.observe(parts[0])
        learner.observe(parts[1])
        assert learner.update()
        learner.observe(parts[2])  # partial
    save_checkpoint(tmp_path / "a2c.ckpt", {"learner": original.state_dict()})
    restored = A2C(config, obs_space, action_space, seed=0)
    restored.load_state_dict(load_checkpoint(tmp_path / "a2c.ckpt")[0]["learner"])
    results = []
    for learner in (original, twin, restored):
        learner.observe(parts[3])
        results.append(learner.update())
    assert results[0] == results[1] == results[2] and results[0]["charts/rollout_size"] == 80
    for other in (twin, restored):
        assert all(torch.equal(x, y) for x, y in zip(original.network.parameters(), other.network.parameters()))


def test_a2c_box_actions_learn_a_continuous_bandit(batch) -> None:
    # One-step episodes from one observation, reward −(a − 1.5)²: the best action is 1.5; the initial mean is near 0.
    learner = A2C(A2CConfig(rollout_steps=64, learning_rate=0.01, hidden_sizes=(16,)), BOX1,
                  spaces.Box(-2.0, 2.0, (1,), np.float32), seed=0)
    obs = np.zeros((64, 1), np.float32)
    rng = np.random.default_rng(0)

    def greedy_action() -> float:
        return float(learner.policy(explore=False).act(obs[:1], rng=rng)[0, 0])

    start = greedy_action()
    for _ in range(100):
        actions = learner.policy(explore=True).act(obs, rng=rng)
        learner.observe(batch(obs, actions, -((actions[:, 0] - 1.5) ** 2), obs, terminated=np.ones(64)))
        metrics = learner.update()
    assert abs(start) < 0.2 and abs(greedy_action() - 1.5) < 0.2
    assert metrics["charts/action_std"] < 0.8  # the Gaussian narrows around the optimum (it starts at std 1)


def test_a2c_learns_cartpole() -> None:
    obs_space, action_space = cartpole_spaces()
    learner = A2C(A2CConfig(rollout_steps=40), obs_space, action_space, seed=0)
    collector = VectorCollector(lambda: games.make("gym/CartPole-v1"), 8, seed=0)
    while collector.num_env_steps < 20_000:
        learner.observe(collector.collect(learner.policy(explore=True), 5)["agent_0"])
        learner.update()
    assert greedy_return(learner, "gym/CartPole-v1", episodes=10, seed=123) >= 100.0


@pytest.mark.parametrize(
    "cls, overrides, field",
    [
        (ReinforceConfig, {"num_episodes": 0}, "reinforce.num_episodes"),
        (ReinforceConfig, {"baseline": 1}, "reinforce.baseline"),
        (ReinforceConfig, {"baseline": False, "normalize_values": True}, "reinforce.normalize_values"),
        (ReinforceConfig, {"max_grad_norm": -1.0}, "reinforce.max_grad_norm"),
        (A2CConfig, {"rollout_steps": 1.5}, "a2c.rollout_steps"),
        (A2CConfig, {"gae_lambda": 2.0}, "a2c.gae_lambda"),
        (A2CConfig, {"activation": "sigmoid"}, "a2c.activation"),
    ],
)
def test_bad_config_raises_config_error_naming_the_field(cls, overrides, field) -> None:
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        cls(**overrides)
    with pytest.raises(ConfigError, match="A2CConfig"):
        A2C(ReinforceConfig(), BOX1, spaces.Discrete(2), seed=0)
