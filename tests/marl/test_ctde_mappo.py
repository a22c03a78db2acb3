"""MAPPO: the centralised critic sees every observation; learns a one-step coordination game; exact resume; seeds."""

from __future__ import annotations

import numpy as np
import torch

from marl.collector import VectorCollector
from marl.config import train_config_from_dict
from marl.ctde.mappo import MAPPO, MAPPOConfig
from marl.train import Trainer

torch.set_num_threads(1)


def run(tmp_path, game: str, trainer_config: dict, steps: int, seed: int = 0, name: str = "run", eval_episodes: int = 0) -> Trainer:
    config = train_config_from_dict({"train": {
        "game": game, "trainer": "mappo", "trainer_config": trainer_config, "num_envs": 4, "num_env_steps": steps,
        "seed": seed, "eval_every": 0, "eval_episodes": eval_episodes, "checkpoint_every": 0, "log_every": steps,
    }})
    trainer = Trainer.create(config, tmp_path / name)
    trainer.run(progress=False)
    return trainer


def params(m: MAPPO) -> list[torch.Tensor]:
    return [p.detach().clone() for p in m._parameters]


def test_critic_sees_every_agents_observation(tmp_path) -> None:
    trainer = run(tmp_path, "mpe/simple_spread", {"rollout_steps": 64, "minibatch_size": 96, "num_epochs": 1}, 64)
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


def test_learns_a_one_step_coordination_game(tmp_path) -> None:
    trainer = run(tmp_path, "matrix/coordination", {"rollout_steps": 64, "minibatch_size": 64, "num_epochs": 4,
                                                    "learning_rate": 3e-3, "entropy_coef": 0.0}, 3000, eval_episodes=10)
    assert trainer.last_eval["eval/mean_return"] == 1.0  # both greedy players pick the same action
    policies = trainer.learners.policies(explore=True)
    probs = [policies[a].action_probabilities(np.zeros((1, 4), dtype=np.float32))[0] for a in ("player_0", "player_1")]
    assert probs[0].argmax() == probs[1].argmax() and min(p.max() for p in probs) > 0.9  # nearly deterministic


def test_state_dict_round_trip_and_seeds(tmp_path) -> None:
    small = {"rollout_steps": 48, "minibatch_size": 48, "num_epochs": 2}
    a = run(tmp_path, "mpe/simple_spread", small, 120, seed=5, name="a").learners
    b = run(tmp_path, "mpe/simple_spread", small, 120, seed=5, name="b").learners
    c = run(tmp_path, "mpe/simple_spread", small, 120, seed=6, name="c").learners
    assert all(torch.equal(x, y) for x, y in zip(params(a), params(b)))
    assert not all(torch.equal(x, y) for x, y in zip(params(a), params(c)))
    assert a._stored > 0  # a partial rollout is part of the state
    copy = MAPPO(MAPPOConfig(**small), a.game, seed=77)
    copy.load_state_dict(a.state_dict())
    batch = VectorCollector(a.game.make_env, 4, 3).collect(a.policies(explore=True), 12)
    for learner in (a, copy):
        learner.observe(batch)
        assert learner.update()
    assert all(torch.equal(x, y) for x, y in zip(params(a), params(copy)))
    assert a.value_normalizer.state_dict() == copy.value_normalizer.state_dict()
