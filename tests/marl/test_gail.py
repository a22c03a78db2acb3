"""GAIL and GAIfO around a generator learner (marl.imitation.gail)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import games
from marl.checkpoint import load_checkpoint, save_checkpoint
from marl.collector import VectorCollector
from marl.errors import ConfigError
from marl.imitation.demonstrations import save_demonstrations
from marl.imitation.gail import AdversarialImitation, GAIfOConfig, GAILConfig, gail_reward
from marl.play import UniformRandomPolicy
from tests.marl.imitation_experts import CARTPOLE, cartpole_demonstrations

_PPO = {"rollout_steps": 256, "num_epochs": 4, "minibatch_size": 64, "learning_rate": 2.5e-4, "entropy_coef": 0.01}


class _Recorder:
    """Stands in for the generator: keeps what it was handed."""

    def __init__(self) -> None:
        self.seen = []

    def observe(self, transitions) -> None:
        self.seen.append(transitions)

    def update(self) -> dict:
        return {}


@pytest.fixture(scope="module")
def demos():
    return cartpole_demonstrations(3)


def _spaces():
    env = games.make(CARTPOLE)
    return env.observation_space("agent_0"), env.action_space("agent_0")


def _random_rows(steps: int, seed: int = 0):
    env = games.make(CARTPOLE)
    collector = VectorCollector(lambda: games.make(CARTPOLE), 1, seed)
    return collector.collect({"agent_0": UniformRandomPolicy(env.action_space("agent_0"))}, steps)["agent_0"]


def test_the_generator_sees_softplus_of_the_logits_and_never_the_environments_reward(demos) -> None:
    learner = AdversarialImitation(GAILConfig(inner_config=_PPO), *_spaces(), seed=0, demonstrations=demos)
    learner.inner = _Recorder()
    batch = _random_rows(50)
    learner.observe(batch)
    handed = learner.inner.seen[0]
    np.testing.assert_allclose(handed.rewards, np.log1p(np.exp(learner.logits(batch))), rtol=1e-6)
    assert not np.allclose(handed.rewards, batch.rewards)
    np.testing.assert_array_equal(handed.obs, batch.obs)
    assert float(gail_reward(torch.tensor([0.0]))) == pytest.approx(np.log(2.0))  # −log(1 − ½)


def test_gail_looks_at_actions_and_gaifo_at_the_next_observation_only(demos) -> None:
    batch = _random_rows(40)
    flipped = dataclasses.replace(batch, actions=1 - batch.actions)
    moved = dataclasses.replace(batch, next_obs=batch.next_obs + 0.5)
    gail = AdversarialImitation(GAILConfig(inner_config=_PPO), *_spaces(), seed=0, demonstrations=demos)
    gaifo = AdversarialImitation(GAIfOConfig(inner_config=_PPO), *_spaces(), seed=0, demonstrations=demos)
    assert gaifo.algorithm == "gaifo"
    assert not np.allclose(gail.logits(batch), gail.logits(flipped))
    np.testing.assert_array_equal(gail.logits(batch), gail.logits(moved))
    np.testing.assert_array_equal(gaifo.logits(batch), gaifo.logits(flipped))
    assert not np.allclose(gaifo.logits(batch), gaifo.logits(moved))


def test_a_round_trains_the_discriminator_on_the_logistic_loss_to_tell_expert_from_generated(demos) -> None:
    config = GAILConfig(inner_config=_PPO, round_rows=200, batch_size=128, disc_updates=1)
    learner = AdversarialImitation(config, *_spaces(), seed=0, demonstrations=demos)
    learner.inner = _Recorder()
    batch = _random_rows(200)
    learner.observe(batch)
    # The loss of one step, written out: mean BCE of expert rows against 1 and generated rows against 0, halved.
    state = {k: v.clone() for k, v in learner.discriminator.state_dict().items()}
    rng_state = learner.rng.bit_generator.state
    metrics = learner.update()
    learner.discriminator.load_state_dict(state)
    learner.rng.bit_generator.state = rng_state
    expert = learner.expert[torch.from_numpy(learner.rng.integers(0, len(learner.expert), 128))]
    generated = torch.from_numpy(learner.buffer[learner.rng.integers(0, len(learner.buffer), 128)])
    with torch.no_grad():
        e, g = learner.discriminator(expert).squeeze(-1), learner.discriminator(generated).squeeze(-1)
    expected = float((-F.logsigmoid(e).mean() - F.logsigmoid(-g).mean()) / 2)
    assert metrics["losses/discriminator"] == pytest.approx(expected, rel=1e-5)
    for _ in range(60):
        learner.observe(batch)
        metrics = learner.update()
    # Random play starts where the expert starts, so some of its rows look like the expert's.
    assert metrics["charts/discriminator_accuracy"] > 0.8
    assert learner.logits(batch).mean() < 0 < learner.logits(demos.transitions()).mean()
    assert learner.rounds == 61


def test_gail_with_ppo_imitates_the_cartpole_expert(tmp_path, demos) -> None:
    from marl.config import train_config_from_dict
    from marl.train import train

    path = save_demonstrations(tmp_path / "demos.npz", demos)
    config = train_config_from_dict({"train": {
        "game": CARTPOLE, "learner": "gail", "num_envs": 4, "num_env_steps": 30000, "eval_every": 10000,
        "eval_episodes": 5, "seed": 0,
        "learner_config": {"demonstrations": str(path), "inner_config": {**_PPO, "rollout_steps": 512}}}})
    train(config, tmp_path / "run", progress=False)
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    evals = [r["eval/mean_return"] for r in rows if "eval/mean_return" in r]
    assert max(evals) >= 300  # a random policy keeps CartPole up for about 22 steps
    assert any("charts/agent_0/discriminator_accuracy" in r for r in rows)


def test_a_restored_learner_continues_exactly(tmp_path, demos) -> None:
    config = GAILConfig(inner_config={**_PPO, "rollout_steps": 64, "minibatch_size": 32}, batch_size=32)
    first = AdversarialImitation(config, *_spaces(), seed=2, demonstrations=demos)
    batches = [_random_rows(64, seed) for seed in range(3)]
    first.observe(batches[0])
    first.update()
    tensors = {"learner": first.state_dict()}
    save_checkpoint(tmp_path / "c.pt", tensors)
    second = AdversarialImitation(config, *_spaces(), seed=7, demonstrations=demos)
    second.load_state_dict(load_checkpoint(tmp_path / "c.pt")[0]["learner"])
    for learner in (first, second):
        for batch in batches[1:]:
            learner.observe(batch)
            learner.update()
    for (k, a), b in zip(first.discriminator.state_dict().items(), second.discriminator.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    np.testing.assert_array_equal(first.logits(batches[0]), second.logits(batches[0]))
    obs = batches[0].obs[:8]
    np.testing.assert_array_equal(first.policy(False).action_probabilities(obs),
                                  second.policy(False).action_probabilities(obs))


def test_configuration_errors_name_their_keys(demos) -> None:
    with pytest.raises(ConfigError, match="gaifo.state_only"):
        GAIfOConfig(state_only=False)
    with pytest.raises(ConfigError, match="gail.inner: unknown learner 'ppoo'"):
        GAILConfig(inner="ppoo")
    with pytest.raises(ConfigError, match="gail.inner_config"):
        GAILConfig(inner_config={"rollout_step": 3})
    with pytest.raises(ConfigError, match="gail.round_rows"):
        AdversarialImitation(GAILConfig(inner="dqn"), *_spaces(), seed=0, demonstrations=demos)
    with pytest.raises(ConfigError, match="gail.demonstrations: a demonstrations file is required"):
        AdversarialImitation(GAILConfig(), *_spaces(), seed=0)
