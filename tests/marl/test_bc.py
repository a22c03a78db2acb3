"""Behavioural cloning (marl.imitation.bc)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from gymnasium import spaces

import games
from marl.errors import CheckpointError, ConfigError
from marl.imitation.bc import BCConfig, BehaviourCloning
from marl.imitation.demonstrations import Demonstrations, save_demonstrations
from marl.play import play_episodes
from tests.marl.imitation_experts import CARTPOLE, cartpole_demonstrations


def _synthetic(obs: np.ndarray, actions: np.ndarray, mask: np.ndarray | None = None) -> Demonstrations:
    n = len(actions)
    return Demonstrations(obs=obs, actions=actions, rewards=np.zeros(n), next_obs=obs, terminated=np.zeros(n, bool),
                          truncated=np.zeros(n, bool), episode=np.zeros(n, np.int64), agent=np.zeros(n, np.int64),
                          legal_mask=mask, meta={"agents": ["agent_0"]})


def test_the_loss_is_the_masked_negative_log_likelihood_minus_the_entropy_bonus_plus_l2() -> None:
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(6, 3)).astype(np.float32)
    mask = np.array([[1, 1, 1], [0, 1, 1], [1, 0, 1], [1, 1, 0], [0, 0, 1], [1, 1, 1]], dtype=np.int8)
    actions = np.array([0, 2, 0, 1, 2, 1])
    config = BCConfig(hidden_sizes=(8,), entropy_coef=0.1, l2_weight=0.01)
    bc = BehaviourCloning(config, spaces.Box(-5, 5, (3,)), spaces.Discrete(3), seed=1,
                          demonstrations=_synthetic(obs, actions, mask))
    loss, metrics = bc.loss(torch.arange(6))
    with torch.no_grad():
        logits = bc.network.actor(torch.from_numpy(obs)).double().numpy()
    logits = np.where(mask == 1, logits, -np.inf)
    log_p = logits - np.logaddexp.reduce(logits, axis=1, keepdims=True)
    p = np.exp(log_p)
    nll = -np.mean(log_p[np.arange(6), actions])
    entropy = np.mean(-np.sum(p * np.where(p > 0, log_p, 0.0), axis=1))
    l2 = sum(float((w.detach().double() ** 2).sum()) for w in bc.network.actor.parameters())
    assert metrics["losses/bc_nll"] == pytest.approx(nll, rel=1e-5)
    assert metrics["losses/entropy"] == pytest.approx(entropy, rel=1e-5)
    assert float(loss.detach()) == pytest.approx(nll - 0.1 * entropy + 0.01 * l2, rel=1e-5)


def test_a_cloned_policy_puts_no_mass_on_illegal_actions_and_learns_the_legal_choice() -> None:
    obs = np.repeat(np.eye(2, dtype=np.float32), 16, axis=0)
    # In state 0 only actions 1 and 2 are legal and the expert picks 2; in state 1 it picks 0.
    mask = np.where(obs[:, :1] == 1, [[0, 1, 1]], [[1, 1, 1]]).astype(np.int8)
    actions = np.where(obs[:, 0] == 1, 2, 0)
    bc = BehaviourCloning(BCConfig(), spaces.Box(0, 1, (2,)), spaces.Discrete(3), seed=0,
                          demonstrations=_synthetic(obs, actions, mask))
    bc.fit(epochs=100)
    probs = bc.policy(explore=True).action_probabilities(obs[[0, -1]], mask[[0, -1]])
    assert probs[0, 0] == 0.0 and probs[0, 2] > 0.95 and probs[1, 0] > 0.95


def test_box_actions_fit_the_experts_linear_map() -> None:
    rng = np.random.default_rng(3)
    obs = rng.uniform(-1, 1, size=(512, 2)).astype(np.float32)
    actions = (obs @ np.array([[0.5], [-0.3]])).astype(np.float32)
    bc = BehaviourCloning(BCConfig(hidden_sizes=(32,), entropy_coef=0.0), spaces.Box(-1, 1, (2,)),
                          spaces.Box(-2, 2, (1,)), seed=0, demonstrations=_synthetic(obs, actions))
    before = float(bc.network.log_std.detach())
    bc.fit(steps=3000)
    greedy = bc.policy(explore=False).act(obs[:64], rng=rng)
    assert np.max(np.abs(greedy - actions[:64])) < 0.1
    assert float(bc.network.log_std.detach()) < before - 1.0  # the Gaussian narrows onto the expert's actions


def test_cloning_five_cartpole_episodes_keeps_the_pole_up() -> None:
    demos = cartpole_demonstrations(5)
    env = games.make(CARTPOLE)
    bc = BehaviourCloning(BCConfig(), env.observation_space("agent_0"), env.action_space("agent_0"), seed=0,
                          demonstrations=demos)
    metrics = bc.fit(steps=1500)
    assert metrics["charts/bc_accuracy"] > 0.9
    stats = play_episodes(env, {"agent_0": bc.policy(explore=False)}, episodes=10, seed=100)
    assert np.mean(stats.returns["agent_0"]) >= 475


def test_marl_train_with_learner_bc_evaluates_the_clone_and_resumes_exactly(tmp_path) -> None:
    from marl.config import train_config_from_dict
    from marl.train import resume, train

    path = save_demonstrations(tmp_path / "demos.npz", cartpole_demonstrations(4))

    def config(steps: int):
        return train_config_from_dict({"train": {
            "game": CARTPOLE, "learner": "bc", "learner_config": {"demonstrations": str(path), "gradient_steps": 50},
            "steps_per_update": 100, "num_env_steps": steps, "eval_every": 800, "eval_episodes": 3, "checkpoint_every": 800, "seed": 0}})

    train(config(1600), tmp_path / "run", progress=False)
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [r["eval/mean_return"] for r in rows if "eval/mean_return" in r][-1] >= 400
    # Stop at 800 and resume: the same final network as the uninterrupted run.
    train(config(800), tmp_path / "part", progress=False)
    resume(tmp_path / "part", ["num_env_steps=1600"], progress=False)
    from marl.train import load_policies

    full, part = load_policies(tmp_path / "run"), load_policies(tmp_path / "part")
    for (w1, b1), (w2, b2) in zip(full.policies["agent_0"].layers, part.policies["agent_0"].layers):
        np.testing.assert_array_equal(w1, w2)
        np.testing.assert_array_equal(b1, b2)


def test_bad_datasets_and_calls_raise_typed_errors(tmp_path) -> None:
    box, discrete = spaces.Box(-5, 5, (4,)), spaces.Discrete(2)
    with pytest.raises(ConfigError, match="bc.gamma: not used"):
        BCConfig(gamma=0.5)
    with pytest.raises(ConfigError, match="bc.demonstrations: a demonstrations file is required"):
        BehaviourCloning(BCConfig(), box, discrete, seed=0)
    demos = cartpole_demonstrations(1)
    with pytest.raises(ConfigError, match="do not fit this game"):
        BehaviourCloning(BCConfig(), spaces.Box(-5, 5, (3,)), discrete, seed=0, demonstrations=demos)
    with pytest.raises(ConfigError, match="asked for 2 episodes"):
        BehaviourCloning(BCConfig(episodes=2), box, discrete, seed=0, demonstrations=demos)
    bc = BehaviourCloning(BCConfig(), box, discrete, seed=0, demonstrations=demos)
    with pytest.raises(ConfigError, match="epochs or steps"):
        bc.fit(epochs=1, steps=1)
    other = BehaviourCloning(BCConfig(), box, discrete, seed=0, demonstrations=cartpole_demonstrations(2))
    with pytest.raises(CheckpointError, match="demonstration rows"):
        other.load_state_dict(bc.state_dict())
