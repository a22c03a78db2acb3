"""MAPPO: the centralised critic sees every observation; learns a one-step coordination game; exact resume; seeds."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl.collector import VectorCollector
from marl.ctde.mappo import MAPPO, MAPPOConfig
from marl.errors import ConfigError

torch.set_num_threads(1)


def params(m: MAPPO) -> list[torch.Tensor]:
    return [p.detach().clone() for p in m._parameters]


def test_critic_sees_every_agents_observation(tmp_path, train_joint) -> None:
    small = {"rollout_steps": 64, "minibatch_size": 96, "num_epochs": 1}
    trainer = train_joint(tmp_path, "mappo", "mpe/simple_spread", small, 64)
    mappo: MAPPO = trainer.learners
    assert mappo.critic[0].in_features == 3 * 18 + 3 and mappo.actor[0].in_features == 18 + 3
    state = torch.from_numpy(np.random.default_rng(0).normal(size=(1, 54)).astype(np.float32)).requires_grad_(True)
    ids = torch.tensor([[1.0, 0.0, 0.0]])
    mappo.critic(torch.cat([state, ids], dim=1)).sum().backward()
    grad = state.grad.abs().reshape(3, 18).sum(dim=1)
    assert (grad > 0).all()  # agent_0's value depends on agent_1's and agent_2's observations too
    rng = np.random.default_rng(1)
    obs = {a: rng.normal(size=(2, 18)).astype(np.float32) for a in mappo.agents}
    before = mappo.values(mappo.global_state(obs), 0)
    obs["agent_2"] = obs["agent_2"] + 1.0
    assert not np.allclose(before, mappo.values(mappo.global_state(obs), 0))


def test_learns_a_one_step_coordination_game(tmp_path, train_joint) -> None:
    config = {"rollout_steps": 64, "minibatch_size": 64, "num_epochs": 4, "learning_rate": 3e-3, "entropy_coef": 0.0}
    trainer = train_joint(tmp_path, "mappo", "matrix/coordination", config, 3000, eval_episodes=10)
    assert trainer.last_eval["eval/mean_return"] == 1.0  # both greedy players pick the same action
    policies = trainer.learners.policies(explore=True)
    probs = [policies[a].action_probabilities(np.zeros((1, 4), dtype=np.float32))[0] for a in ("player_0", "player_1")]
    assert probs[0].argmax() == probs[1].argmax() and min(p.max() for p in probs) > 0.9  # nearly deterministic


def test_state_dict_round_trip_and_seeds(tmp_path, train_joint, check_joint_resume) -> None:
    small = {"rollout_steps": 48, "minibatch_size": 48, "num_epochs": 2}
    a = train_joint(tmp_path, "mappo", "mpe/simple_spread", small, 120, seed=5, name="a").learners
    b = train_joint(tmp_path, "mappo", "mpe/simple_spread", small, 120, seed=5, name="b").learners
    c = train_joint(tmp_path, "mappo", "mpe/simple_spread", small, 120, seed=6, name="c").learners
    assert all(torch.equal(x, y) for x, y in zip(params(a), params(b)))
    assert not all(torch.equal(x, y) for x, y in zip(params(a), params(c)))
    assert a._stored > 0  # a partial rollout is part of the state
    copy = MAPPO(MAPPOConfig(**small), a.game, seed=77)
    check_joint_resume(a, copy, params, 12)
    assert a.value_normalizer.state_dict() == copy.value_normalizer.state_dict()


def test_target_kl_stops_the_epochs(tmp_path, train_joint) -> None:
    trainer = train_joint(tmp_path, "mappo", "mpe/simple_spread", {"rollout_steps": 48, "minibatch_size": 48}, 48).learners
    batch = VectorCollector(trainer.game.make_env, 4, 3).collect(trainer.policies(explore=True), 12)
    for target_kl, steps in ((None, 10 * 3), (1e-12, 1)):  # 144 agent rows: 3 minibatches per epoch
        mappo = MAPPO(MAPPOConfig(rollout_steps=48, minibatch_size=48, target_kl=target_kl), trainer.game, seed=0)
        mappo.observe(batch)
        metrics = mappo.update()
        # With a tiny target the first minibatch (KL 0: π_θ = π_old) steps and the second stops the epochs.
        assert metrics["shared/charts/minibatch_steps"] == steps
        assert metrics["shared/charts/early_stopped"] == float(target_kl is not None)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"hidden_sizes": ()}, r"mappo\.hidden_sizes: expected at least 1 value"),
        ({"clip_coef": 0.0}, r"mappo\.clip_coef: expected a value > 0"),
        ({"normalize_values": "yes"}, r"mappo\.normalize_values: expected bool"),
    ],
)
def test_bad_config_raises_config_error_naming_the_field(overrides, message) -> None:
    with pytest.raises(ConfigError, match=message):
        MAPPOConfig(**overrides)
