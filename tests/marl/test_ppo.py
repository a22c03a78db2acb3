"""marl.learners.ppo: the PPO losses by hand (A13.177, A13.178), GAE with truncation through the learner,
masks, Box actions, state dicts and seeding, and learning CartPole."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from gymnasium import spaces

import games
from marl.checkpoint import load_checkpoint, save_checkpoint
from marl.collector import VectorCollector
from marl.core import DiscretePolicy, Learner, Transitions
from marl.errors import CheckpointError, ConfigError
from marl.learners.ppo import (
    PPO,
    PPOConfig,
    clipped_surrogate_loss,
    clipped_value_loss,
    explained_variance,
)
from marl.normalization import ValueNormalizer

torch.set_num_threads(1)

BOX1 = spaces.Box(-10.0, 10.0, (1,), np.float32)


def linear_critic(learner: PPO, weight: float, bias: float) -> None:
    """Make V(s) = weight · s + bias exactly (the learner must have hidden_sizes=() and 1-D observations)."""
    (layer,) = [m for m in learner.network.critic if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        layer.weight.fill_(weight)
        layer.bias.fill_(bias)


def cartpole_data(learner: PPO, seed: int, steps: int, num_envs: int = 2) -> list[Transitions]:
    """`steps` lockstep steps of CartPole collected with the learner's current exploring policy, per collect call of 50."""
    collector = VectorCollector(lambda: games.make("gym/CartPole-v1"), num_envs, seed=seed)
    return [collector.collect(learner.policy(True), 50)["agent_0"] for _ in range(steps // 50)]


def cartpole_spaces():
    """CartPole's observation and action spaces."""
    env = games.make("gym/CartPole-v1")
    return env.observation_space("agent_0"), env.action_space("agent_0")


# --- the losses, by hand -----------------------------------------------------------------------


def test_clipped_surrogate_loss_matches_a_hand_computation_and_its_gradient_vanishes_where_clipped() -> None:
    # ratios 2, 1.5, 0.5, 0.5, 1.1 with advantages 1, -2, 1, -1, 3 and ϵ = 0.2:
    # min(2·1, 1.2·1) = 1.2 | min(-3, -2.4) = -3 | min(0.5, 0.8) = 0.5 | min(-0.5, -0.8) = -0.8 | min(3.3, 3.3) = 3.3
    new = torch.log(torch.tensor([0.5, 0.9, 0.3, 0.2, 0.55], dtype=torch.float64)).requires_grad_()
    old = torch.log(torch.tensor([0.25, 0.6, 0.6, 0.4, 0.5], dtype=torch.float64))
    adv = torch.tensor([1.0, -2.0, 1.0, -1.0, 3.0], dtype=torch.float64)
    loss, clip_fraction = clipped_surrogate_loss(new, old, adv, 0.2)
    assert float(loss.detach()) == pytest.approx(-(1.2 - 3.0 + 0.5 - 0.8 + 3.3) / 5)  # -0.24
    assert float(clip_fraction) == pytest.approx(4 / 5)
    loss.backward()
    # d(-r·Â/5)/d log π = -r·Â/5 on the rows the min takes unclipped; rows 0 and 3 are clipped: no gradient.
    np.testing.assert_allclose(new.grad.numpy(), [0.0, 0.6, -0.1, 0.0, -0.66], atol=1e-12)


def test_clipped_value_loss_matches_a_hand_computation() -> None:
    values = torch.tensor([1.0, 3.0, 0.0], dtype=torch.float64)
    old = torch.tensor([0.5, 2.0, 0.2], dtype=torch.float64)
    targets = torch.tensor([2.0, 2.5, -1.0], dtype=torch.float64)
    # max((1-2)², (0.7-2)²) = 1.69 | max((3-2.5)², (2.2-2.5)²) = 0.25 | max((0+1)², (0+1)²) = 1
    assert float(clipped_value_loss(values, old, targets, 0.2)) == pytest.approx((1.69 + 0.25 + 1.0) / 3)
    assert float(clipped_value_loss(values, old, targets, None)) == pytest.approx((1.0 + 0.25 + 1.0) / 3)


# --- GAE through the learner -------------------------------------------------------------------


@pytest.fixture
def gae_rollout(batch) -> Transitions:
    """Two streams: a truncation, a termination and a cut at the rollout end."""
    # Stream env 0: s=1 -> 2 (r 1), s=2 -> 3 (r 0, truncated), then a new episode s=0 -> 1 (r 2, terminated).
    # Stream env 1, interleaved: s=1 -> 0 (r 1), cut by the end of the rollout.
    return batch(
        obs=[1, 1, 2, 0], actions=[0, 1, 1, 0], rewards=[1, 1, 0, 2], next_obs=[2, 0, 3, 1],
        terminated=[0, 0, 0, 1], truncated=[0, 0, 1, 0], env=[0, 1, 0, 0], episode=[0, 2, 0, 1],
    )


def test_gae_through_the_learner_bootstraps_truncation_and_the_rollout_end_but_not_termination(gae_rollout) -> None:
    config = PPOConfig(rollout_steps=4, minibatch_size=4, num_epochs=1, gamma=0.5, gae_lambda=0.5, hidden_sizes=())
    learner = PPO(config, BOX1, spaces.Discrete(2), seed=0)
    linear_critic(learner, 2.0, 1.0)  # V(0)=1, V(1)=3, V(2)=5, V(3)=7
    estimates = learner.estimate(gae_rollout, config.gae_lambda)
    # δ: row0 1 + .5·5 − 3 = .5; row1 1 + .5·1 − 3 = −1.5 (cut: V(next)); row2 0 + .5·7 − 5 = −1.5 (truncated:
    # V(next)); row3 2 − 1 = 1 (terminated: no bootstrap). Â_row0 = .5 + .25 · Â_row2 = .125.
    expected_adv = np.array([0.125, -1.5, -1.5, 1.0])
    expected_values = np.array([3.0, 3.0, 5.0, 1.0])
    np.testing.assert_allclose(estimates.values, expected_values, rtol=1e-6)
    np.testing.assert_allclose(estimates.advantages, expected_adv, rtol=1e-6)
    np.testing.assert_allclose(estimates.returns, expected_adv + expected_values, rtol=1e-6)
    # The update learns from exactly these targets: its explained variance is 1 − Var(Â) / Var(Â + V).
    learner.observe(gae_rollout)
    metrics = learner.update()
    expected_ev = 1.0 - np.var(expected_adv) / np.var(expected_adv + expected_values)
    assert metrics["charts/explained_variance"] == pytest.approx(expected_ev, rel=1e-5)


# --- the policy: masks, probabilities, Box actions ---------------------------------------------


def test_illegal_actions_get_zero_probability_and_are_never_sampled(batch) -> None:
    learner = PPO(PPOConfig(hidden_sizes=(8,)), spaces.Box(-1, 1, (3,), np.float32), spaces.Discrete(4), seed=3)
    with torch.no_grad():  # make action 1 (illegal in most rows below) by far the most likely
        learner.network.actor[-1].bias.copy_(torch.tensor([0.0, 5.0, 0.0, 0.0]))
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (3000, 3)).astype(np.float32)
    masks = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [1, 0, 0, 1]], dtype=np.int8)[rng.integers(0, 3, 3000)]
    policy = learner.policy(explore=True)
    assert isinstance(policy, DiscretePolicy)
    probs = policy.action_probabilities(obs, masks)
    assert np.all(probs[masks == 0] == 0.0) and np.allclose(probs.sum(axis=1), 1.0)
    actions = policy.act(obs, masks, rng=np.random.default_rng(1))
    assert np.all(masks[np.arange(len(actions)), actions] == 1)
    # Rows masked [1, 0, 1, 0] split evenly between 0 and 2 (1 is illegal); rows [0, 1, 0, 1] almost always take 1.
    even = (masks == [1, 0, 1, 0]).all(axis=1)
    assert abs(np.mean(actions[even] == 0) - 0.5) < 0.05
    assert np.mean(actions[(masks == [0, 1, 0, 1]).all(axis=1)] == 1) > 0.95
    # Greedy: the best legal action, never the (better) illegal one.
    greedy = learner.policy(explore=False)
    best = greedy.act(obs[:3], masks[:3], rng=rng)
    assert all(masks[i, best[i]] == 1 for i in range(3))
    np.testing.assert_array_equal(greedy.action_probabilities(obs[:3], masks[:3])[np.arange(3), best], 1.0)
    # The learner's own log-probabilities agree with the snapshot's, masks included.
    data = batch(obs[:50], actions[:50], np.zeros(50), obs[:50], mask=masks[:50])
    log_probs = learner.estimate(data, 0.95).log_probs
    np.testing.assert_allclose(log_probs, np.log(probs[np.arange(50), actions[:50]]), rtol=1e-5)
    with pytest.raises(ConfigError, match="no legal action"):
        policy.act(obs[:1], np.zeros((1, 4), np.int8), rng=rng)


def test_discrete_actions_numbered_from_a_start_other_than_zero(batch) -> None:
    learner = PPO(PPOConfig(rollout_steps=4, minibatch_size=4), BOX1, spaces.Discrete(3, start=1), seed=0)
    actions = learner.policy(True).act(np.zeros((500, 1), np.float32), rng=np.random.default_rng(0))
    assert set(actions.tolist()) == {1, 2, 3}
    learner.observe(batch([0, 1, 2, 3], [1, 2, 3, 3], [1, 0, 0, 1], [1, 2, 3, 4]))
    assert math.isfinite(learner.update()["losses/policy"])
    with pytest.raises(ConfigError, match="actions must lie in"):
        learner.observe(batch([0], [0], [0], [1]))


def test_snapshot_policy_matches_the_torch_network_for_shared_and_separate_networks() -> None:
    obs_space, action_space = cartpole_spaces()
    obs = np.random.default_rng(0).normal(size=(20, 4)).astype(np.float32)
    for shared in (False, True):
        learner = PPO(PPOConfig(shared_network=shared, hidden_sizes=(16, 16)), obs_space, action_space, seed=1)
        with torch.no_grad():
            for p in learner.network.actor.parameters():
                p.mul_(100.0)  # far from uniform, so that a wrong forward pass shows
            torch_probs = learner.network.distribution(torch.from_numpy(obs)).probs.numpy()
        np.testing.assert_allclose(learner.policy(True).action_probabilities(obs), torch_probs, atol=1e-5)
    # The shared trunk learns from both the policy and the value loss.
    learner = PPO(PPOConfig(shared_network=True, rollout_steps=100, minibatch_size=50), obs_space, action_space, seed=0)
    trunk_before = [p.detach().clone() for p in learner.network.trunk.parameters()]
    value_head_before = [p.detach().clone() for p in learner.network.critic.parameters()]
    learner.observe(cartpole_data(learner, seed=0, steps=50)[0])
    assert math.isfinite(learner.update()["losses/value"])
    assert not any(torch.equal(a, b) for a, b in zip(trunk_before, learner.network.trunk.parameters()))
    assert not any(torch.equal(a, b) for a, b in zip(value_head_before, learner.network.critic.parameters()))
    shared_params = sum(p.numel() for p in PPO(PPOConfig(shared_network=True), obs_space, action_space, 0).network.parameters())
    separate_params = sum(p.numel() for p in PPO(PPOConfig(), obs_space, action_space, 0).network.parameters())
    assert shared_params == (4 * 64 + 64) + (64 * 64 + 64) + (64 * 2 + 2) + (64 + 1)
    assert separate_params == shared_params + (4 * 64 + 64) + (64 * 64 + 64)


def test_box_actions_on_pendulum_run_with_finite_losses_and_use_the_unclipped_sample() -> None:
    env = games.make("gym/Pendulum-v1")
    obs_space, action_space = env.observation_space("agent_0"), env.action_space("agent_0")
    config = PPOConfig(rollout_steps=400, minibatch_size=100, num_epochs=2, initial_log_std=1.0, normalize_values=True)
    learner = PPO(config, obs_space, action_space, seed=0)
    collector = VectorCollector(lambda: games.make("gym/Pendulum-v1"), 2, seed=0)
    data = collector.collect(learner.policy(True), 200)["agent_0"]
    assert data.actions.shape == (400, 1) and data.truncated.sum() == 2  # Pendulum's 200-step time limit
    assert np.abs(data.actions).max() > 2.0  # std e ≈ 2.7: samples leave the box [-2, 2]; the env clips them
    # log π of the recorded (unclipped) actions is the Gaussian density at those actions.
    estimates = learner.estimate(data, config.gae_lambda)
    with torch.no_grad():
        mean = learner.network.actor(learner.encode(data.obs)).numpy()[:, 0]
    log_std = float(learner.network.log_std.detach())
    expected = -0.5 * ((data.actions[:, 0] - mean) / math.exp(log_std)) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    np.testing.assert_allclose(estimates.log_probs, expected, rtol=1e-4, atol=1e-4)
    learner.observe(data)
    metrics = learner.update()
    assert all(math.isfinite(metrics[k]) for k in ("losses/policy", "losses/value", "losses/entropy", "charts/approx_kl"))
    assert metrics["charts/action_std"] == pytest.approx(math.exp(log_std), rel=0.05)
    learner.observe(collector.collect(learner.policy(True), 200)["agent_0"])
    assert math.isfinite(learner.update()["losses/value"])
    greedy = learner.policy(explore=False).act(np.random.default_rng(0).normal(size=(50, 3)) * 5, rng=np.random.default_rng(0))
    assert greedy.shape == (50, 1) and np.all(np.abs(greedy) <= 2.0)


# --- the update's schedule and options ---------------------------------------------------------


def test_update_waits_for_a_full_rollout_then_learns_and_clears_it() -> None:
    obs_space, action_space = cartpole_spaces()
    learner = PPO(PPOConfig(rollout_steps=150, minibatch_size=50, num_epochs=3), obs_space, action_space, seed=0)
    assert isinstance(learner, Learner)
    parts = cartpole_data(learner, seed=0, steps=150)  # 100 transitions per call
    learner.observe(parts[0])
    assert learner.update() == {}
    learner.observe(parts[1])
    metrics = learner.update()
    assert metrics["charts/rollout_size"] == 200 and metrics["charts/minibatch_steps"] == 3 * 4
    for key in ("losses/policy", "losses/value", "losses/entropy", "charts/approx_kl", "charts/clip_fraction",
                "charts/explained_variance"):
        assert math.isfinite(metrics[key]), key
    assert 0.0 <= metrics["charts/clip_fraction"] < 1.0 and metrics["losses/entropy"] == pytest.approx(math.log(2), abs=0.02)
    assert learner.update() == {}  # cleared
    assert learner.num_updates == 1 and learner.num_transitions == 200


def test_target_kl_stops_the_epochs_and_the_learning_rate_anneals() -> None:
    obs_space, action_space = cartpole_spaces()
    config = PPOConfig(rollout_steps=100, minibatch_size=25, num_epochs=5, target_kl=1e-12, lr_anneal_steps=1000,
                       learning_rate=1e-3)
    learner = PPO(config, obs_space, action_space, seed=0)
    parts = cartpole_data(learner, seed=0, steps=100)
    learner.observe(parts[0])
    first = learner.update()
    # The first minibatch sees π_θ = π_old (KL 0) and steps; the next one's KL is positive: stop.
    assert first["charts/early_stopped"] == 1.0 and first["charts/minibatch_steps"] == 1 and first["charts/epochs"] == 0
    assert first["charts/learning_rate"] == pytest.approx(1e-3)
    learner.observe(parts[1])
    second = learner.update()
    assert second["charts/learning_rate"] == pytest.approx(1e-3 * (1 - 100 / 1000))
    assert learner.optimizer.param_groups[0]["lr"] == pytest.approx(0.9e-3)
    assert second["charts/clip_coef"] == pytest.approx(0.2)  # not annealed unless asked


def test_an_annealed_clip_follows_the_learning_rate_and_clips_more_ratios() -> None:
    runs = {}
    for anneal in (True, False):
        config = PPOConfig(rollout_steps=100, minibatch_size=100, num_epochs=10, learning_rate=1e-2,
                           lr_anneal_steps=400, anneal_clip=anneal)
        learner = PPO(config, *cartpole_spaces(), seed=0)
        metrics = []
        for part in cartpole_data(learner, seed=0, steps=150):  # the same three rollouts of 100 for both
            learner.observe(part)
            metrics.append(learner.update())
        runs[anneal] = [(m["charts/clip_coef"], m["charts/clip_fraction"]) for m in metrics]
    assert [c for c, _ in runs[True]] == pytest.approx([0.2, 0.15, 0.1])  # 0.2 × (1 − 0, 100, 200 of 400)
    assert [c for c, _ in runs[False]] == pytest.approx([0.2, 0.2, 0.2])
    assert runs[True][0] == runs[False][0]  # the same first update
    assert runs[True][1][1] > runs[False][1][1] and runs[True][2][1] > runs[False][2][1]  # narrower: more clipped
    with pytest.raises(ConfigError, match="ppo.anneal_clip"):
        PPOConfig(anneal_clip=True)


def test_value_normalizer_tracks_the_exact_running_mean_and_std() -> None:
    rng = np.random.default_rng(0)
    parts = [rng.normal(5.0, 3.0, size=n) for n in (7, 100, 1, 40)]
    normalizer = ValueNormalizer()
    assert normalizer.normalize(np.array([2.0]))[0] == 2.0  # identity before any data
    for part in parts:
        normalizer.update(part)
    everything = np.concatenate(parts)
    assert normalizer.mean == pytest.approx(everything.mean()) and normalizer.std == pytest.approx(everything.std())
    np.testing.assert_allclose(normalizer.denormalize(normalizer.normalize(everything)), everything)
    restored = ValueNormalizer()
    restored.load_state_dict(normalizer.state_dict())
    assert restored.normalize(3.0) == normalizer.normalize(3.0)
    assert math.isnan(explained_variance(np.zeros(3), np.ones(3))) and explained_variance(everything, everything) == 1.0


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"rollout_steps": 0}, "rollout_steps"),
        ({"minibatch_size": True}, "minibatch_size"),
        ({"clip_coef": 0.0}, "clip_coef"),
        ({"gamma": 1.5}, "gamma"),
        ({"gae_lambda": -0.1}, "gae_lambda"),
        ({"learning_rate": float("nan")}, "learning_rate"),
        ({"target_kl": 0.0}, "target_kl"),
        ({"hidden_sizes": (64, 0)}, "hidden_sizes"),
        ({"activation": "gelu"}, "activation"),
        ({"shared_network": True, "hidden_sizes": ()}, "hidden_sizes"),
        ({"normalize_values": "yes"}, "normalize_values"),
    ],
)
def test_bad_config_raises_config_error_naming_the_field(overrides, field) -> None:
    with pytest.raises(ConfigError, match=rf"ppo\.{field}"):
        PPOConfig(**overrides)


def test_unsupported_spaces_and_seeds_are_rejected(batch) -> None:
    with pytest.raises(ConfigError, match="action_space"):
        PPO(PPOConfig(), BOX1, spaces.MultiDiscrete([2, 2]), seed=0)
    with pytest.raises(ConfigError, match="bounded Box"):
        PPO(PPOConfig(), BOX1, spaces.Box(-np.inf, np.inf, (1,)), seed=0)
    with pytest.raises(ConfigError, match="seed"):
        PPO(PPOConfig(), BOX1, spaces.Discrete(2), seed=-1)
    learner = PPO(PPOConfig(), BOX1, spaces.Discrete(2), seed=0)
    with pytest.raises(ConfigError, match="obs"):
        learner.observe(batch(np.zeros((2, 3)), [0, 1], [0, 0], np.zeros((2, 3))))


# --- seeds and state dicts ---------------------------------------------------------------------


def parameters(learner: PPO) -> list[torch.Tensor]:
    """Copies of every network parameter."""
    return [p.detach().clone() for p in learner.network.parameters()]


def test_same_seed_gives_identical_learners_and_updates() -> None:
    obs_space, action_space = cartpole_spaces()
    config = PPOConfig(rollout_steps=100, minibatch_size=32, num_epochs=2)
    a, b, c = (PPO(config, obs_space, action_space, seed=s) for s in (5, 5, 6))
    assert all(torch.equal(x, y) for x, y in zip(parameters(a), parameters(b)))
    assert not all(torch.equal(x, y) for x, y in zip(parameters(a), parameters(c)))
    data = cartpole_data(a, seed=0, steps=50)[0]
    a.observe(data)
    b.observe(data)
    assert a.update() == b.update()
    assert all(torch.equal(x, y) for x, y in zip(parameters(a), parameters(b)))


def test_state_dict_round_trip_through_a_checkpoint_gives_an_identical_next_update(tmp_path) -> None:
    obs_space, action_space = cartpole_spaces()
    config = PPOConfig(rollout_steps=150, minibatch_size=32, num_epochs=2, normalize_values=True, lr_anneal_steps=10_000)
    original = PPO(config, obs_space, action_space, seed=0)
    parts = cartpole_data(original, seed=1, steps=200)  # 4 batches of 100
    original.observe(parts[0])
    original.observe(parts[1])
    assert original.update()  # learned once: optimiser moments, RNG, value statistics all moved
    original.observe(parts[2])  # a partial rollout, held in the state
    save_checkpoint(tmp_path / "ppo.ckpt", {"learner": original.state_dict()})
    tensors, _ = load_checkpoint(tmp_path / "ppo.ckpt")
    restored = PPO(config, obs_space, action_space, seed=99)
    restored.load_state_dict(tensors["learner"])
    obs = np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)
    np.testing.assert_array_equal(original.policy(True).action_probabilities(obs), restored.policy(True).action_probabilities(obs))
    original.observe(parts[3])
    restored.observe(parts[3])
    first, second = original.update(), restored.update()
    assert first == second and first["charts/rollout_size"] == 200
    assert all(torch.equal(x, y) for x, y in zip(parameters(original), parameters(restored)))
    with pytest.raises(CheckpointError):
        PPO(PPOConfig(hidden_sizes=(32,)), obs_space, action_space, seed=0).load_state_dict(tensors["learner"])


# --- learning ----------------------------------------------------------------------------------


def greedy_return(learner: PPO, game: str, episodes: int, seed: int) -> float:
    """Mean return of fresh episodes played by the greedy policy."""
    collector = VectorCollector(lambda: games.make(game), episodes, seed=seed)
    collector.collect_episodes(learner.policy(explore=False), episodes)
    return float(np.mean(collector.episode_stats().returns["agent_0"]))


def test_ppo_learns_cartpole_within_30k_env_steps() -> None:
    obs_space, action_space = cartpole_spaces()
    config = PPOConfig(rollout_steps=512, minibatch_size=128, num_epochs=10, learning_rate=2e-3, lr_anneal_steps=30_000)
    learner = PPO(config, obs_space, action_space, seed=0)
    collector = VectorCollector(lambda: games.make("gym/CartPole-v1"), 8, seed=0)
    while collector.num_env_steps + 512 <= 30_000:  # 8 copies × 64 steps: one rollout per collect
        learner.observe(collector.collect(learner.policy(explore=True), 64)["agent_0"])
        learner.update()
    assert learner.num_transitions == collector.num_env_steps == 58 * 512
    assert greedy_return(learner, "gym/CartPole-v1", episodes=10, seed=123) >= 200.0


# --- the convolutional torso -------------------------------------------------------------------


def test_conv_torso_correlates_the_leading_features_as_an_image_and_appends_the_rest() -> None:
    from scipy.signal import correlate2d

    from marl.learners.actor_critic import ConvTorso

    torso = ConvTorso(obs_dim=2 * 3 * 4 + 2, shape=(2, 3, 4), channels=(2,), activation="relu")
    rng = np.random.default_rng(0)
    kernel = rng.normal(size=(2, 2, 3, 3))
    bias = np.array([0.3, -0.2])
    with torch.no_grad():
        torso.conv[0].weight.copy_(torch.from_numpy(kernel))
        torso.conv[0].bias.copy_(torch.from_numpy(bias))
    obs = rng.normal(size=(5, 26)).astype(np.float32)
    out = torso(torch.from_numpy(obs)).detach().numpy()
    assert torso.out_dim == 2 * 12 + 2 and out.shape == (5, 26)
    for row in range(5):
        image = obs[row, :24].reshape(2, 3, 4)
        for channel in range(2):
            # 'same' cross-correlation with zero padding, summed over input planes, then ReLU
            expected = sum(correlate2d(image[c], kernel[channel, c], mode="same") for c in range(2)) + bias[channel]
            np.testing.assert_allclose(out[row, channel * 12 : (channel + 1) * 12], np.maximum(expected, 0).ravel(), atol=1e-5)
        np.testing.assert_array_equal(out[row, 24:], obs[row, 24:])  # the features after the image, unchanged


def connect_four_spaces():
    """OpenSpiel connect four's observation (a Dict with the action mask) and action spaces."""
    env = games.make("openspiel/connect_four")
    agent = env.possible_agents[0]
    return env.observation_space(agent), env.action_space(agent)


def test_convolutional_snapshot_matches_the_torch_network_and_survives_a_checkpoint(tmp_path) -> None:
    obs_space, action_space = connect_four_spaces()
    rng = np.random.default_rng(1)
    obs = (rng.random((12, 126)) < 0.3).astype(np.float32)
    masks = (rng.random((12, 7)) < 0.7).astype(np.int8)
    masks[:, 3] = 1
    for shared in (False, True):
        config = PPOConfig(conv_channels=(4, 4), conv_input_shape=(3, 6, 7), hidden_sizes=(16,), shared_network=shared,
                           rollout_steps=64, minibatch_size=32, num_epochs=1)
        learner = PPO(config, obs_space, action_space, seed=2)
        with torch.no_grad():
            for p in learner.network.actor.parameters():
                p.mul_(30.0)  # far from uniform, so that a wrong forward pass shows
            torch_probs = learner.network.distribution(torch.from_numpy(obs), torch.from_numpy(masks.astype(bool))).probs.numpy()
        policy = learner.policy(True)
        np.testing.assert_allclose(policy.action_probabilities(obs, masks), torch_probs, atol=1e-5)
        # The snapshot is frozen: changing the learner's network afterwards leaves it alone.
        with torch.no_grad():
            for p in learner.network.parameters():
                p.zero_()
        np.testing.assert_allclose(policy.action_probabilities(obs, masks), torch_probs, atol=1e-5)
        with pytest.raises(TypeError, match="actor_module"):
            learner.network.actor_layers()
    # Checkpoint round trip of a convolutional learner.
    config = PPOConfig(conv_channels=(4,), conv_input_shape=(3, 6, 7), hidden_sizes=(16,))
    original = PPO(config, obs_space, action_space, seed=3)
    save_checkpoint(tmp_path / "conv.ckpt", {"learner": original.state_dict()})
    tensors, _ = load_checkpoint(tmp_path / "conv.ckpt")
    restored = PPO(config, obs_space, action_space, seed=4)
    restored.load_state_dict(tensors["learner"])
    np.testing.assert_array_equal(original.policy(True).action_probabilities(obs, masks),
                                  restored.policy(True).action_probabilities(obs, masks))
    with pytest.raises(CheckpointError):
        PPO(PPOConfig(hidden_sizes=(16,)), obs_space, action_space, seed=0).load_state_dict(tensors["learner"])


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"conv_channels": (8,)}, "conv_input_shape"),
        ({"conv_channels": (8,), "conv_input_shape": (6, 7)}, "conv_input_shape"),
        ({"conv_channels": (0,), "conv_input_shape": (3, 6, 7)}, "conv_channels"),
        ({"conv_input_shape": (3, 6, 7)}, "conv_channels"),
    ],
)
def test_bad_conv_config_raises_config_error_naming_the_field(overrides, field) -> None:
    with pytest.raises(ConfigError, match=rf"ppo\.{field}"):
        PPOConfig(**overrides)


def test_a_conv_input_larger_than_the_observation_is_a_config_error() -> None:
    obs_space, action_space = connect_four_spaces()
    with pytest.raises(ConfigError, match="conv_input_shape"):
        PPO(PPOConfig(conv_channels=(4,), conv_input_shape=(4, 6, 7)), obs_space, action_space, seed=0)
