"""marl.learners.ddpg / td3 / sac and their kit, marl.learners.off_policy: hand-checked targets, the tanh log-prob, masks, bootstrapping, state, learning.

The learning tests use two tiny games defined here (no gymnasium env inside): `Reach1D`, a
continuous 1-D point to steer to the origin (10 steps, then a time-limit truncation), and
`MaskedContexts`, a three-round contextual game whose best-paying action is always illegal.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv
from torch import nn

import games
from marl.checkpoint import load_checkpoint, save_checkpoint
from marl.collector import VectorCollector
from marl.core import DiscretePolicy, Learner, Policy, Transitions
from marl.errors import CheckpointError, ConfigError
from marl.learners.ddpg import DDPG, DDPGConfig
from marl.learners.off_policy import ActionScaling, ExplorationNoise, bootstrap_weights, polyak_update, tensor_batch
from marl.learners.sac import SAC, SACConfig, discrete_soft_value, squashed_gaussian_log_prob
from marl.learners.td3 import TD3, TD3Config
from marl.play import UniformRandomPolicy

torch.set_num_threads(1)

AGENT = "agent_0"


# --- tiny games --------------------------------------------------------------------------------


class Reach1D(ParallelEnv):
    """Steer x (start uniform in [-1.5, 1.5]) to 0 with steps a in [-0.5, 0.5]; reward −x² of the step's start, truncated after 10."""

    metadata = {"name": "reach_1d"}
    horizon = 10

    def __init__(self) -> None:
        self.possible_agents = [AGENT]
        self.agents: list[str] = []
        self._observation_space = spaces.Box(-2.0, 2.0, (1,), np.float32)
        self._action_space = spaces.Box(-0.5, 0.5, (1,), np.float32)

    def observation_space(self, agent):
        return self._observation_space

    def action_space(self, agent):
        return self._action_space

    def reset(self, seed=None, options=None):
        self.x = float(np.random.default_rng(seed).uniform(-1.5, 1.5))
        self.t = 0
        self.agents = [AGENT]
        return {AGENT: np.array([self.x], np.float32)}, {AGENT: {}}

    def step(self, actions):
        step = float(np.clip(np.asarray(actions[AGENT]).reshape(-1)[0], -0.5, 0.5))
        # The reward is for where the point was: the action only pays off later, through bootstrapping.
        reward = -self.x**2
        self.x = float(np.clip(self.x + step, -2.0, 2.0))
        self.t += 1
        truncated = self.t >= self.horizon
        if truncated:
            self.agents = []
        obs = {AGENT: np.array([self.x], np.float32)}
        return obs, {AGENT: reward}, {AGENT: False}, {AGENT: truncated}, {AGENT: {}}


# Payoff of each action per context; the largest payoff of each context sits on its illegal action.
CONTEXT_PAYOFFS = np.array([[0.0, 1.0, 0.2, 3.0], [0.5, 0.0, 3.0, 0.2], [3.0, 0.1, 0.3, 1.0]])
CONTEXT_MASKS = np.array([[1, 1, 1, 0], [1, 1, 0, 1], [0, 1, 1, 1]], dtype=np.int8)
BEST_LEGAL = np.array([1, 0, 3])


class MaskedContexts(ParallelEnv):
    """Three rounds; each shows a random context (one-hot) and its action mask; payoff from CONTEXT_PAYOFFS."""

    metadata = {"name": "masked_contexts"}
    rounds = 3

    def __init__(self) -> None:
        self.possible_agents = [AGENT]
        self.agents: list[str] = []
        self._observation_space = spaces.Dict(
            {"observation": spaces.Box(0.0, 1.0, (3,), np.float32), "action_mask": spaces.Box(0, 1, (4,), np.int8)}
        )
        self._action_space = spaces.Discrete(4)

    def observation_space(self, agent):
        return self._observation_space

    def action_space(self, agent):
        return self._action_space

    def _observe(self):
        return {"observation": np.eye(3, dtype=np.float32)[self.context], "action_mask": CONTEXT_MASKS[self.context].copy()}

    def reset(self, seed=None, options=None):
        self.rng = np.random.default_rng(seed)
        self.context = int(self.rng.integers(3))
        self.t = 0
        self.agents = [AGENT]
        return {AGENT: self._observe()}, {AGENT: {}}

    def step(self, actions):
        action = int(actions[AGENT])
        assert CONTEXT_MASKS[self.context, action], "an illegal action was played"
        reward = float(CONTEXT_PAYOFFS[self.context, action])
        self.t += 1
        self.context = int(self.rng.integers(3))
        truncated = self.t >= self.rounds
        if truncated:
            self.agents = []
        return {AGENT: self._observe()}, {AGENT: reward}, {AGENT: False}, {AGENT: truncated}, {AGENT: {}}


# --- helpers ---------------------------------------------------------------------------------------

BOX_OBS = spaces.Box(-1.0, 1.0, (3,), np.float32)
BOX_ACTIONS = spaces.Box(np.array([-2.0, 0.0], np.float32), np.array([2.0, 1.0], np.float32))
DISCRETE_OBS = spaces.Box(-1.0, 1.0, (3,), np.float32)
DISCRETE_ACTIONS = spaces.Discrete(4)
SMALL = dict(hidden_sizes=(16, 16), batch_size=8, learning_starts=0, buffer_size=1000)
REACH = dict(hidden_sizes=(32, 32), batch_size=64, learning_starts=200, gamma=0.9,
             actor_learning_rate=1e-3, critic_learning_rate=1e-3, buffer_size=10_000)


def box_transitions(n: int, seed: int, terminated=None, truncated=None, action_space=BOX_ACTIONS) -> Transitions:
    """Random transitions over BOX_OBS and `action_space`."""
    rng = np.random.default_rng(seed)
    low, high = action_space.low, action_space.high
    return Transitions(
        obs=rng.uniform(-1, 1, (n, 3)).astype(np.float32),
        actions=rng.uniform(low, high, (n, *action_space.shape)).astype(np.float32),
        rewards=rng.normal(size=n).astype(np.float32),
        next_obs=rng.uniform(-1, 1, (n, 3)).astype(np.float32),
        terminated=np.zeros(n, bool) if terminated is None else np.asarray(terminated, bool),
        truncated=np.zeros(n, bool) if truncated is None else np.asarray(truncated, bool),
        info={"env_index": np.zeros(n, np.int64)},
    )


def discrete_transitions(n: int, seed: int, terminated=None, truncated=None) -> Transitions:
    """Random masked transitions over DISCRETE_OBS and four actions (each row has at least one legal action)."""
    rng = np.random.default_rng(seed)
    masks = (rng.random((n, 4)) < 0.6).astype(np.int8)
    masks[np.arange(n), rng.integers(0, 4, n)] = 1
    next_masks = (rng.random((n, 4)) < 0.6).astype(np.int8)
    next_masks[np.arange(n), rng.integers(0, 4, n)] = 1
    actions = np.array([rng.choice(np.flatnonzero(m)) for m in masks], dtype=np.int64)
    return Transitions(
        obs=rng.uniform(-1, 1, (n, 3)).astype(np.float32),
        actions=actions,
        rewards=rng.normal(size=n).astype(np.float32),
        next_obs=rng.uniform(-1, 1, (n, 3)).astype(np.float32),
        terminated=np.zeros(n, bool) if terminated is None else np.asarray(terminated, bool),
        truncated=np.zeros(n, bool) if truncated is None else np.asarray(truncated, bool),
        legal_mask=masks,
        next_legal_mask=next_masks,
        info={"env_index": np.zeros(n, np.int64)},
    )


def make_learner(kind: str, seed: int = 0, **overrides):
    """A small learner of `kind` ("ddpg", "ddpg_ou", "td3", "sac", "sac_discrete")."""
    options = {**SMALL, **overrides}
    if kind == "ddpg":
        return DDPG(DDPGConfig(**options), BOX_OBS, BOX_ACTIONS, seed)
    if kind == "ddpg_ou":
        return DDPG(DDPGConfig(noise_type="ou", **options), BOX_OBS, BOX_ACTIONS, seed)
    if kind == "td3":
        return TD3(TD3Config(**options), BOX_OBS, BOX_ACTIONS, seed)
    if kind == "sac":
        return SAC(SACConfig(**options), BOX_OBS, BOX_ACTIONS, seed)
    if kind == "sac_discrete":
        return SAC(SACConfig(**options), DISCRETE_OBS, DISCRETE_ACTIONS, seed)
    raise ValueError(kind)


def data_for(kind: str, n: int, seed: int, **flags) -> Transitions:
    """Transitions that fit the learner `kind`."""
    return discrete_transitions(n, seed, **flags) if kind == "sac_discrete" else box_transitions(n, seed, **flags)


def batch_for(learner, transitions: Transitions):
    """The learner's tensor form of `transitions` (what its target and gradient step take)."""
    return learner.batch(transitions)


def parameters(learner) -> list[torch.Tensor]:
    """Every parameter of every network of a learner, in a fixed order."""
    modules, _ = learner.parts()
    return [p.detach().clone() for name in sorted(modules) for p in modules[name].parameters()]


class ConstantActor(nn.Module):
    """A stub deterministic actor: the same unit-box action for every observation."""

    def __init__(self, action) -> None:
        super().__init__()
        self.action = torch.as_tensor(action, dtype=torch.float32)

    def forward(self, obs):
        return self.action.expand(len(obs), -1).clone()


class LinearQ(nn.Module):
    """A stub critic Q(s, a) = bias + s·w_s + a·w_a, so targets can be computed by hand."""

    def __init__(self, bias, w_s, w_a) -> None:
        super().__init__()
        self.bias = float(bias)
        self.w_s = torch.as_tensor(w_s, dtype=torch.float32)
        self.w_a = torch.as_tensor(w_a, dtype=torch.float32)

    def forward(self, obs, action):
        return self.bias + obs @ self.w_s + action @ self.w_a


class TableQ(nn.Module):
    """A stub discrete critic: Q(s, ·) = the same row of values for every observation."""

    def __init__(self, values) -> None:
        super().__init__()
        self.values = torch.as_tensor(values, dtype=torch.float32)

    def forward(self, obs):
        return self.values.expand(len(obs), -1).clone()


def train(learner, make_env, steps: int, seed: int) -> None:
    """The off-policy loop: one collected step, observe, update."""
    collector = VectorCollector(make_env, 1, seed=seed)
    for _ in range(steps):
        learner.observe(collector.collect(learner.policy(explore=True), 1)[AGENT])
        learner.update()


def mean_return(policy: Policy, make_env, episodes: int, seed: int) -> float:
    """Mean undiscounted return of `policy` over fresh episodes."""
    collector = VectorCollector(make_env, 4, seed=seed)
    collector.collect_episodes(policy, episodes)
    return float(np.mean(collector.episode_stats().returns[AGENT]))


# --- configs and construction ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: DDPGConfig(tau=0.0), "ddpg.tau"),
        (lambda: DDPGConfig(gamma=1.5), "ddpg.gamma"),
        (lambda: DDPGConfig(batch_size=0), "ddpg.batch_size"),
        (lambda: DDPGConfig(learning_starts=True), "ddpg.learning_starts"),
        (lambda: DDPGConfig(noise_type="pink"), "ddpg.noise_type"),
        (lambda: DDPGConfig(ou_theta=0.0), "ddpg.ou_theta"),
        (lambda: DDPGConfig(hidden_sizes=(64, 0)), "ddpg.hidden_sizes"),
        (lambda: DDPGConfig(target_network_frequency=0), "ddpg.target_network_frequency"),
        (lambda: TD3Config(policy_delay=0), "td3.policy_delay"),
        (lambda: TD3Config(noise_clip=-0.1), "td3.noise_clip"),
        (lambda: TD3Config(actor_learning_rate=0.0), "td3.actor_learning_rate"),
        (lambda: SACConfig(alpha=0.0), "sac.alpha"),
        (lambda: SACConfig(target_entropy_scale=1.5), "sac.target_entropy_scale"),
        (lambda: SACConfig(autotune="yes"), "sac.autotune"),
        (lambda: SACConfig(log_std_min=3.0), "sac.log_std_min"),
        (lambda: SACConfig(target_entropy=float("nan")), "sac.target_entropy"),
    ],
)
def test_bad_config_values_raise_config_error_naming_the_field(make, field) -> None:
    with pytest.raises(ConfigError, match="^" + re.escape(field) + ": "):
        make()


def test_configs_from_a_file_name_the_key_path_and_normalise_values() -> None:
    from marl.learners.registry import learner_config

    with pytest.raises(ConfigError, match=r"^train\.learner_config\.tau: expected a value > 0\.0, got 0"):
        learner_config("ddpg", {"tau": 0}, "train")
    with pytest.raises(ConfigError, match=r"^train\.learner_config\.noise_type: unknown value 'pink' \(choose from gaussian, ou\)"):
        learner_config("td3", {"noise_type": "pink"}, "train")
    with pytest.raises(ConfigError, match=r"^train\.learner_config\.hidden_sizes\[1\]: expected int"):
        learner_config("sac", {"hidden_sizes": [8, "x"]}, "train")
    with pytest.raises(ConfigError, match=r"^train\.learner_config: sac\.log_std_min: must be below sac\.log_std_max"):
        learner_config("sac", {"log_std_min": 1.0, "log_std_max": 0.5}, "train")
    config = learner_config("td3", {"hidden_sizes": [8, 8], "gamma": 1, "policy_delay": 3.0}, "train")
    assert config.hidden_sizes == (8, 8) and type(config.gamma) is float and config.policy_delay == 3
    with pytest.raises(ConfigError, match=r"^ddpg\.exploration_noise: expected a value < inf"):
        DDPGConfig(exploration_noise=math.inf)


def test_constructors_reject_wrong_configs_spaces_and_seeds() -> None:
    assert DDPGConfig(hidden_sizes=[8, 8]).hidden_sizes == (8, 8)  # YAML lists become tuples
    with pytest.raises(ConfigError, match="DDPGConfig"):
        DDPG(TD3Config(), BOX_OBS, BOX_ACTIONS, 0)
    with pytest.raises(ConfigError, match="finite bounds"):
        TD3(TD3Config(), BOX_OBS, spaces.Box(-np.inf, np.inf, (1,), np.float32), 0)
    with pytest.raises(ConfigError, match="Box action space"):
        DDPG(DDPGConfig(), BOX_OBS, spaces.Discrete(3), 0)
    with pytest.raises(ConfigError, match="seed"):
        SAC(SACConfig(), BOX_OBS, BOX_ACTIONS, -1)
    learner = make_learner("sac_discrete")
    assert isinstance(learner, Learner) and isinstance(learner.policy(False), DiscretePolicy)
    with pytest.raises(ConfigError, match="actions must lie"):
        learner.observe(_with_actions(discrete_transitions(3, 0), [0, 4, 1]))


def _with_actions(transitions: Transitions, actions) -> Transitions:
    transitions.actions = np.asarray(actions, dtype=np.int64)
    return transitions


# --- shared pieces -----------------------------------------------------------------------------


def test_action_scaling_maps_the_unit_box_onto_the_env_box_and_back() -> None:
    scaling = ActionScaling(BOX_ACTIONS)
    unit = np.array([[-1.0, -1.0], [0.0, 0.0], [1.0, 1.0], [0.5, 3.0]])
    env = scaling.to_env(unit)
    assert env.dtype == np.float32
    np.testing.assert_allclose(env, [[-2.0, 0.0], [0.0, 0.5], [2.0, 1.0], [1.0, 1.0]])  # last row clipped
    np.testing.assert_allclose(scaling.to_unit(env[:3]), unit[:3], atol=1e-7)


def test_bootstrap_weights_keep_truncated_rows_and_drop_terminated_ones() -> None:
    t = box_transitions(3, 0, terminated=[0, 1, 0], truncated=[0, 0, 1])
    np.testing.assert_allclose(bootstrap_weights(t, 0.9), [0.9, 0.0, 0.9])
    t.info["discount"] = np.array([0.81, 0.81, 0.729])  # n-step rows bring their own γ^m
    np.testing.assert_allclose(bootstrap_weights(t, 0.9), [0.81, 0.0, 0.729], rtol=1e-6)


def test_polyak_update_moves_the_target_by_tau() -> None:
    online, target = nn.Linear(2, 1), nn.Linear(2, 1)
    with torch.no_grad():
        online.weight.fill_(1.0), online.bias.fill_(2.0), target.weight.fill_(0.0), target.bias.fill_(0.0)
    polyak_update(online, target, 0.25)
    np.testing.assert_allclose(target.weight.detach().numpy(), 0.25)
    np.testing.assert_allclose(target.bias.detach().numpy(), 0.5)


def test_ou_noise_follows_a13_183_per_stream_and_restarts_when_a_stream_ends() -> None:
    sigma, theta = 0.3, 0.2
    noise = ExplorationNoise("ou", sigma, theta, 2)
    rng, replay = np.random.default_rng(5), np.random.default_rng(5)
    first = noise.sample(3, rng)
    np.testing.assert_allclose(first, sigma * replay.standard_normal((3, 2)))  # n_0 = 0
    second = noise.sample(3, rng)
    np.testing.assert_allclose(second, first - theta * first + sigma * replay.standard_normal((3, 2)))
    ended = box_transitions(2, 0, terminated=[0, 1])
    ended.info["env_index"] = np.array([0, 1])
    noise.end_streams(ended)  # stream 1's episode terminated: only its process restarts
    third = noise.sample(3, rng)
    eps = sigma * replay.standard_normal((3, 2))
    np.testing.assert_allclose(third[[0, 2]], second[[0, 2]] * (1 - theta) + eps[[0, 2]])
    np.testing.assert_allclose(third[1], eps[1])
    gaussian = ExplorationNoise("gaussian", sigma, theta, 2)
    np.testing.assert_allclose(gaussian.sample(4, np.random.default_rng(1)), sigma * np.random.default_rng(1).standard_normal((4, 2)))


def test_exploring_policies_draw_noise_from_the_act_rng_and_stay_in_the_box() -> None:
    obs = np.random.default_rng(0).uniform(-1, 1, (64, 3)).astype(np.float32)
    for kind in ("ddpg", "td3", "sac"):
        learner = make_learner(kind)
        explore = learner.policy(explore=True)
        a1 = explore.act(obs, rng=np.random.default_rng(3))
        a2 = learner.policy(explore=True).act(obs, rng=np.random.default_rng(3))
        a3 = explore.act(obs, rng=np.random.default_rng(4))
        greedy = learner.policy(explore=False)
        g1, g2 = greedy.act(obs, rng=np.random.default_rng(3)), greedy.act(obs, rng=np.random.default_rng(4))
        assert a1.dtype == np.float32 and a1.shape == (64, 2)
        assert np.all(a1 >= BOX_ACTIONS.low) and np.all(a1 <= BOX_ACTIONS.high)
        np.testing.assert_array_equal(a1, a2)  # same rng, same noise
        assert not np.allclose(a1, a3)  # the rng decides the noise
        np.testing.assert_array_equal(g1, g2)  # greedy ignores the rng
        assert not np.allclose(a1, g1)


def test_a_policy_is_a_frozen_snapshot() -> None:
    learner = make_learner("td3", policy_delay=1)
    obs = np.zeros((4, 3), np.float32)
    snapshot = learner.policy(explore=False)
    before = snapshot.act(obs, rng=np.random.default_rng(0))
    learner.observe(box_transitions(32, 1))
    for _ in range(5):
        learner.update()
    assert learner.num_gradient_steps > 0
    np.testing.assert_array_equal(snapshot.act(obs, rng=np.random.default_rng(0)), before)
    assert not np.array_equal(learner.policy(explore=False).act(obs, rng=np.random.default_rng(0)), before)


def test_schedule_random_before_learning_starts_then_gradient_steps_per_train_frequency() -> None:
    learner = make_learner("ddpg", learning_starts=10, train_frequency=2, gradient_steps=3)
    learner.observe(box_transitions(9, 0))
    assert isinstance(learner.policy(explore=True), UniformRandomPolicy)  # the first 10 env steps act at random
    assert not isinstance(learner.policy(explore=False), UniformRandomPolicy)
    assert learner.update() == {}
    learner.observe(box_transitions(1, 0))
    assert learner.update() == {}
    assert not isinstance(learner.policy(explore=True), UniformRandomPolicy)
    learner.observe(box_transitions(1, 1))
    assert learner.update() == {} and learner.num_gradient_steps == 0  # one step past the start: half a round
    learner.observe(box_transitions(1, 2))
    metrics = learner.update()
    assert learner.num_gradient_steps == 3
    assert set(metrics) == {"losses/critic", "losses/actor", "charts/q_mean"}
    learner.observe(box_transitions(5, 3))  # two rounds, one env step of credit left over
    learner.update()
    assert learner.num_gradient_steps == 9
    learner.observe(box_transitions(1, 4))
    learner.update()
    assert learner.num_gradient_steps == 12


# --- hand-checked targets ------------------------------------------------------------------------


def test_ddpg_target_is_r_plus_gamma_q_target_of_the_target_action() -> None:
    learner = make_learner("ddpg", gamma=0.9)
    learner.actor_target = ConstantActor([0.5, -0.25])
    learner.critic_target = LinearQ(1.0, [1.0, 0.0, 0.0], [2.0, 4.0])
    t = box_transitions(3, 0, terminated=[0, 1, 0], truncated=[0, 0, 1])
    y = learner.target(batch_for(learner, t)).numpy()
    q = 1.0 + t.next_obs[:, 0] + 2.0 * 0.5 + 4.0 * -0.25
    np.testing.assert_allclose(y, t.rewards + np.array([0.9, 0.0, 0.9]) * q, rtol=1e-6)


def test_td3_target_takes_the_min_of_the_twin_targets_at_a_clipped_smoothed_action() -> None:
    learner = make_learner("td3", gamma=0.9, target_policy_noise=5.0, noise_clip=0.3)
    mu = np.array([0.9, -0.2], np.float32)
    learner.actor_target = ConstantActor(mu)
    # Q1' grows with a_0, Q2' with a_1: which one is smaller depends on the smoothed action.
    learner.critic1_target = LinearQ(0.0, [1.0, 0.0, 0.0], [1.0, 0.0])
    learner.critic2_target = LinearQ(0.0, [0.0, 1.0, 0.0], [0.0, 1.0])
    t = box_transitions(64, 0, terminated=np.arange(64) % 4 == 1, truncated=np.arange(64) % 4 == 2)
    replay = torch.Generator()
    replay.set_state(learner.generator.get_state())
    y = learner.target(batch_for(learner, t)).numpy()
    xi = (torch.randn((64, 2), generator=replay) * 5.0).numpy()
    clipped = np.clip(xi, -0.3, 0.3)
    assert np.mean(np.abs(xi) > 0.3) > 0.9  # σ_target = 5: the clip is what bounds the noise
    smoothed = np.clip(mu + clipped, -1.0, 1.0)
    assert np.any(smoothed[:, 0] == 1.0)  # 0.9 + 0.3 leaves the box and is clipped back
    q1 = t.next_obs[:, 0] + smoothed[:, 0]
    q2 = t.next_obs[:, 1] + smoothed[:, 1]
    assert np.any(q1 < q2) and np.any(q2 < q1)
    weights = np.where(t.terminated, 0.0, 0.9)
    np.testing.assert_allclose(y, t.rewards + weights * np.minimum(q1, q2), rtol=1e-5, atol=1e-6)
    assert not np.allclose(y, t.rewards + weights * np.maximum(q1, q2))


def test_sac_continuous_target_is_min_twin_q_minus_alpha_log_prob() -> None:
    learner = make_learner("sac", gamma=0.9, alpha=0.5, autotune=False)
    learner.critic1_target = LinearQ(0.0, [0.0, 0.0, 0.0], [10.0, 0.0])
    learner.critic2_target = LinearQ(0.0, [0.0, 0.0, 0.0], [-10.0, 0.0])  # min = −10 |ã_0|
    t = box_transitions(16, 0, terminated=np.arange(16) % 2 == 1)
    batch = batch_for(learner, t)
    replay = torch.Generator()
    replay.set_state(learner.generator.get_state())
    y = learner.target(batch).numpy()
    with torch.no_grad():
        action, log_prob = learner.actor.sample(batch.next_obs, replay)
    expected = t.rewards + np.where(t.terminated, 0.0, 0.9) * (-10.0 * np.abs(action[:, 0].numpy()) - 0.5 * log_prob.numpy())
    np.testing.assert_allclose(y, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kind", ["ddpg", "td3", "sac", "sac_discrete"])
def test_truncation_bootstraps_like_a_continuing_step_and_termination_does_not(kind) -> None:
    learner = make_learner(kind, gamma=0.9)
    base = data_for(kind, 6, 0)

    def target(terminated, truncated):
        t = data_for(kind, 6, 0, terminated=terminated, truncated=truncated)
        learner.generator.manual_seed(11)  # the same smoothing / policy noise for every variant
        return learner.target(batch_for(learner, t)).numpy()

    going_on = target([0] * 6, [0] * 6)
    truncated = target([0] * 6, [1] * 6)
    terminated = target([1] * 6, [0] * 6)
    np.testing.assert_allclose(truncated, going_on)
    np.testing.assert_allclose(terminated, base.rewards)
    assert np.all(np.abs(going_on - base.rewards) > 1e-6)


# --- SAC pieces ------------------------------------------------------------------------------------


def test_tanh_log_prob_correction_matches_a_numerical_change_of_variables() -> None:
    mean = torch.tensor([[0.3, -1.0, 0.8]], dtype=torch.float64)
    log_std = torch.tensor([[-0.5, 0.2, -1.5]], dtype=torch.float64)
    u = torch.tensor([[0.1, -2.0, 1.7]], dtype=torch.float64)
    ours = squashed_gaussian_log_prob(u, mean, log_std).item()
    # log p(a) = log N(u) − log |d tanh(u)/du|, the derivative by central differences.
    h = 1e-5
    derivative = (torch.tanh(u + h) - torch.tanh(u - h)) / (2 * h)
    gaussian = torch.distributions.Normal(mean, log_std.exp()).log_prob(u)
    assert ours == pytest.approx((gaussian - derivative.log()).sum().item(), abs=1e-8)
    # And the density over the open interval (-1, 1) integrates to one (1-D, trapezoid rule).
    a = torch.linspace(-1 + 1e-9, 1 - 1e-9, 400_001, dtype=torch.float64)
    density = squashed_gaussian_log_prob(torch.atanh(a)[:, None], mean[:, :1], log_std[:, :1]).exp()
    assert torch.trapezoid(density, a).item() == pytest.approx(1.0, abs=1e-4)
    # Stable where tanh(u) rounds to ±1 in float32 (the naive log(1 − tanh²) gives −inf there).
    far = squashed_gaussian_log_prob(torch.tensor([[12.0]]), torch.tensor([[12.0]]), torch.tensor([[0.0]]))
    assert torch.isfinite(far).all()


def test_discrete_soft_value_is_the_expectation_over_legal_actions_only() -> None:
    logits = torch.tensor([[0.0, math.log(2.0), 100.0], [1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])
    q = torch.tensor([[1.0, 2.0, math.inf], [1.0, 2.0, 3.0], [5.0, 5.0, 5.0]])
    mask = torch.tensor([[1, 1, 0], [1, 1, 1], [0, 0, 0]], dtype=torch.bool)
    value = discrete_soft_value(q, logits, mask, alpha=0.5).numpy()
    # Row 0: π = (1/3, 2/3, 0) despite the illegal logit of 100; the illegal Q = inf never enters.
    assert value[0] == pytest.approx(1 / 3 * (1 - 0.5 * math.log(1 / 3)) + 2 / 3 * (2 - 0.5 * math.log(2 / 3)), rel=1e-6)
    p = np.exp([1.0, 2.0, 3.0]) / np.exp([1.0, 2.0, 3.0]).sum()
    assert value[1] == pytest.approx(float(np.sum(p * (np.array([1.0, 2.0, 3.0]) - 0.5 * np.log(p)))), rel=1e-6)
    assert value[2] == 0.0  # nothing legal (a terminal observation): no continuation


def test_discrete_sac_gives_masked_actions_zero_probability() -> None:
    learner = make_learner("sac_discrete")
    obs = np.random.default_rng(0).uniform(-1, 1, (200, 3)).astype(np.float32)
    mask = (np.random.default_rng(1).random((200, 4)) < 0.5).astype(np.int8)
    mask[np.arange(200), np.random.default_rng(2).integers(0, 4, 200)] = 1
    explore, greedy = learner.policy(explore=True), learner.policy(explore=False)
    probs = explore.action_probabilities(obs, mask)
    assert np.all(probs[mask == 0] == 0.0) and np.all(probs[mask == 1] > 0.0)
    np.testing.assert_allclose(probs.sum(axis=1), 1.0)
    for _ in range(20):
        actions = explore.act(obs, mask, rng=np.random.default_rng(_))
        assert np.all(mask[np.arange(200), actions] == 1)
    best = greedy.action_probabilities(obs, mask)
    np.testing.assert_array_equal(best.argmax(axis=1), np.where(mask == 1, probs, -1.0).argmax(axis=1))
    np.testing.assert_array_equal(greedy.act(obs, mask, rng=np.random.default_rng(0)), best.argmax(axis=1))


def test_discrete_sac_target_ignores_masked_next_actions() -> None:
    learner = make_learner("sac_discrete", gamma=0.9, alpha=0.2, autotune=False)
    t = discrete_transitions(32, 0)
    batch = batch_for(learner, t)
    values = np.array([1.0, -2.0, 0.5, 3.0], np.float32)
    learner.critic1_target, learner.critic2_target = TableQ(values), TableQ(values + 1.0)
    y = learner.target(batch)
    with torch.no_grad():
        logits = learner.actor(batch.next_obs).numpy().astype(np.float64)
    legal = t.next_legal_mask.astype(bool)
    expected = []
    for row in range(32):
        z = np.where(legal[row], logits[row], -np.inf)
        p = np.exp(z - z.max())
        p /= p.sum()
        terms = [p[a] * (values[a] - 0.2 * np.log(p[a])) for a in range(4) if legal[row, a]]
        expected.append(t.rewards[row] + 0.9 * sum(terms))
    np.testing.assert_allclose(y.numpy(), expected, rtol=1e-5, atol=1e-5)
    # Making every illegal next action look infinitely good changes nothing.
    poisoned = np.where(legal, values, np.inf).astype(np.float32)

    class PoisonedQ(nn.Module):
        def forward(self, obs):
            return torch.from_numpy(poisoned)

    learner.critic1_target = learner.critic2_target = PoisonedQ()
    np.testing.assert_allclose(learner.target(batch).numpy(), y.numpy())


def test_sac_temperature_moves_towards_the_target_entropy() -> None:
    # A fresh discrete policy is near uniform over 4 actions (entropy ≈ log 4): above a target of
    # 0.5·log|legal| α must fall; with the target at the maximum entropy it must rise.
    for scale, direction in ((0.5, -1), (1.0, +1)):
        learner = make_learner("sac_discrete", target_entropy_scale=scale, alpha_learning_rate=1e-2)
        learner.observe(discrete_transitions(64, 0))
        start = learner.alpha
        for _ in range(10):
            learner.observe(discrete_transitions(1, 1))
            metrics = learner.update()
        assert np.sign(learner.alpha - start) == direction and metrics["charts/alpha"] == pytest.approx(learner.alpha)
    continuous = make_learner("sac")
    assert continuous.target_entropy(None, 3).tolist() == [-2.0, -2.0, -2.0]  # −dim(A)


# --- state and seeds -----------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["ddpg_ou", "td3", "sac", "sac_discrete"])
def test_state_dict_round_trip_gives_identical_subsequent_updates(kind, tmp_path) -> None:
    original = make_learner(kind, seed=1)
    original.observe(data_for(kind, 40, 0))
    for _ in range(3):
        original.update()
        original.observe(data_for(kind, 1, 1))
    obs = np.zeros((2, 3), np.float32)
    mask = np.ones((2, 4), np.int8) if kind == "sac_discrete" else None
    original.policy(explore=True).act(obs, mask, rng=np.random.default_rng(0))  # advances OU state
    state = original.state_dict()
    save_checkpoint(tmp_path / "learner.ckpt", {"learner": state})
    from_file = make_learner(kind, seed=99)
    from_file.load_state_dict(load_checkpoint(tmp_path / "learner.ckpt")[0]["learner"])

    def continue_training(learner):
        metrics = []
        for step in range(4):
            learner.observe(data_for(kind, 2, 10 + step))
            metrics.append(learner.update())
        actions = learner.policy(explore=True).act(obs, mask, rng=np.random.default_rng(5))
        return metrics, actions, parameters(learner)

    expected = continue_training(original)
    from_memory = make_learner(kind, seed=98)
    from_memory.load_state_dict(state)  # saved before `original` trained on: the state must be a copy
    for restored in (from_file, from_memory):
        metrics, actions, params = continue_training(restored)
        assert metrics == expected[0] and metrics[0]
        np.testing.assert_array_equal(actions, expected[1])
        assert all(torch.equal(a, b) for a, b in zip(params, expected[2]))


def test_load_state_dict_rejects_other_learners_and_shapes() -> None:
    with pytest.raises(CheckpointError, match="td3"):
        make_learner("ddpg").load_state_dict(make_learner("td3").state_dict())
    with pytest.raises(CheckpointError, match="discrete"):
        make_learner("sac").load_state_dict(make_learner("sac_discrete").state_dict())
    with pytest.raises(CheckpointError):
        make_learner("td3").load_state_dict(make_learner("td3", hidden_sizes=(8,)).state_dict())


@pytest.mark.parametrize("kind", ["ddpg", "td3", "sac"])
def test_same_seed_same_training_and_another_seed_another(kind) -> None:
    def run(seed):
        torch.manual_seed(seed + 123)  # the global torch RNG must not matter
        learner = reach_learner(kind, seed, **{**REACH, "learning_starts": 20, "hidden_sizes": (16,)})
        train(learner, Reach1D, 60, seed=seed)
        return parameters(learner)

    first, again, other = run(3), run(3), run(4)
    assert all(torch.equal(a, b) for a, b in zip(first, again))
    assert not all(torch.equal(a, b) for a, b in zip(first, other))


def test_observations_of_the_wrong_size_are_rejected() -> None:
    learner = make_learner("td3")
    t = box_transitions(4, 0)
    t.obs, t.next_obs = np.zeros((4, 5), np.float32), np.zeros((4, 5), np.float32)
    with pytest.raises(ConfigError, match="features"):
        tensor_batch(t, spaces.Box(-1, 1, (5,)), learner.obs_dim, 0.9, np.zeros((4, 2), np.float32))
    for kind in ("td3", "sac", "sac_discrete"):
        with pytest.raises(ConfigError, match="5 features; the policy takes 3"):
            make_learner(kind).policy(explore=False).act(np.zeros((2, 5), np.float32), rng=np.random.default_rng(0))


# --- learning ------------------------------------------------------------------------------------

def reach_learner(kind: str, seed: int, **options):
    """A DDPG / TD3 / SAC learner for Reach1D's spaces."""
    env = Reach1D()
    config = {"ddpg": DDPGConfig, "td3": TD3Config, "sac": SACConfig}[kind](**options)
    cls = {"ddpg": DDPG, "td3": TD3, "sac": SAC}[kind]
    return cls(config, env.observation_space(AGENT), env.action_space(AGENT), seed)


def random_reach_return() -> float:
    """The uniform-random policy's mean return on Reach1D (about −11)."""
    return mean_return(UniformRandomPolicy(Reach1D().action_space(AGENT)), Reach1D, 40, seed=1000)


@pytest.mark.parametrize("kind", ["ddpg", "td3", "sac"])
def test_continuous_learners_learn_to_reach_the_origin(kind) -> None:
    learner = reach_learner(kind, 0, **REACH)
    train(learner, Reach1D, 1200, seed=0)
    learned = mean_return(learner.policy(explore=False), Reach1D, 40, seed=1000)
    random = random_reach_return()
    # Heading straight for 0 at full speed scores about −1.0 on average (−0.75 of it is the start,
    # which no action changes); random play about −11. Seeds 0–2 all reach about −1.1.
    assert random < -8.0
    assert learned > -1.5


def test_discrete_sac_learns_the_best_legal_action_of_each_context() -> None:
    env = MaskedContexts()
    config = SACConfig(hidden_sizes=(32, 32), batch_size=64, learning_starts=200, gamma=0.5, buffer_size=10_000,
                       actor_learning_rate=1e-3, critic_learning_rate=1e-3, alpha_learning_rate=1e-3)
    learner = SAC(config, env.observation_space(AGENT), env.action_space(AGENT), seed=0)
    train(learner, MaskedContexts, 800, seed=0)  # MaskedContexts asserts no illegal action is ever played
    greedy = learner.policy(explore=False)
    contexts = np.eye(3, dtype=np.float32)
    np.testing.assert_array_equal(greedy.act(contexts, CONTEXT_MASKS, rng=np.random.default_rng(0)), BEST_LEGAL)
    probs = learner.policy(explore=True).action_probabilities(contexts, CONTEXT_MASKS)
    assert np.all(probs[CONTEXT_MASKS == 0] == 0.0)
    assert np.all(probs[np.arange(3), BEST_LEGAL] > 0.5)
    best = CONTEXT_PAYOFFS[np.arange(3), BEST_LEGAL].mean() * MaskedContexts.rounds
    assert mean_return(greedy, MaskedContexts, 40, seed=1000) == pytest.approx(best, abs=0.5)


def test_discrete_sac_learns_cartpole() -> None:
    make_env = lambda: games.make("gym/CartPole-v1")  # noqa: E731
    env = make_env()
    config = SACConfig(hidden_sizes=(64, 64), batch_size=64, learning_starts=500, buffer_size=20_000, tau=0.01,
                       critic_learning_rate=1e-3)
    learner = SAC(config, env.observation_space(AGENT), env.action_space(AGENT), seed=0)
    train(learner, make_env, 2000, seed=0)
    # Random play lasts about 22 steps; seeds 0–2 reach 406, 217 and 166 after 2000 env steps.
    assert mean_return(learner.policy(explore=False), make_env, 8, seed=1000) > 120.0
