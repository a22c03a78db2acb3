"""MADDPG (A13.263): exact Q on a one-step game, target actions from target actors, Gumbel ST, resume, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from marl.buffers import ENV_INDEX, EPISODE_ID, EPISODE_STEP
from marl.core import GameHandle, Transitions
from marl.ctde.maddpg import MADDPG, MADDPGConfig, align_agents, gumbel_softmax_straight_through
from marl.errors import ConfigError

torch.set_num_threads(1)


def handle(game_id: str, **options) -> GameHandle:
    import games

    probe = games.make(game_id, **options)
    agents = tuple(probe.possible_agents)
    h = GameHandle(game_id, dict(options), lambda: games.make(game_id, **options), agents,
                   {a: probe.observation_space(a) for a in agents}, {a: probe.action_space(a) for a in agents},
                   games.spec(game_id).kind)
    probe.close()
    return h


def params(trainer: MADDPG) -> list[torch.Tensor]:
    return [p.detach().clone() for m in trainer._modules().values() for p in m.state_dict().values()]


def test_gumbel_straight_through_is_one_hot_forward_with_a_softmax_gradient() -> None:
    logits = torch.tensor([[0.5, -1.0, 2.0, 0.0], [0.0, 0.0, 0.0, 0.0]], requires_grad=True)
    sample = gumbel_softmax_straight_through(logits, 1.0, torch.Generator().manual_seed(3))
    assert torch.equal(sample.detach().sum(dim=1), torch.ones(2))
    assert set(sample.detach().flatten().tolist()) <= {0.0, 1.0}
    (sample * torch.tensor([1.0, 2.0, 3.0, 4.0])).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 1e-3
    # The gradient is the soft sample's: rows sum to zero (softmax Jacobian), not all zero.
    assert torch.allclose(logits.grad.sum(dim=1), torch.zeros(2), atol=1e-6)


def test_centralized_critic_learns_the_exact_joint_payoffs_of_a_one_step_game(tmp_path, train_joint) -> None:
    # Prisoner's dilemma, one round (terminates): Q_i(x0, a1, a2) must equal player i's payoff.
    trainer = train_joint(tmp_path, "maddpg", "matrix/prisoners_dilemma", {
        "batch_size": 128, "learning_starts": 256, "train_frequency": 4, "actor_learning_rate": 1e-3,
        "critic_learning_rate": 1e-2, "buffer_size": 4096,
    }, 3000)
    maddpg = trainer.learners
    payoffs = [np.array([[5, 0], [10, 1]]), np.array([[5, 10], [0, 1]])]
    obs = torch.zeros(4, 8)  # both players see the all-zero "no previous round" observation
    joint = torch.tensor([[1, 0, 1, 0], [1, 0, 0, 1], [0, 1, 1, 0], [0, 1, 0, 1]], dtype=torch.float32)
    for i in range(2):
        with torch.no_grad():
            q = maddpg.q_values(i, obs, joint).numpy()
        expected = np.array([payoffs[i][a, b] for a in range(2) for b in range(2)], dtype=np.float64)
        np.testing.assert_allclose(q, expected, atol=0.05)


def _batch(maddpg: MADDPG, actions: list[np.ndarray], rng: np.random.Generator, terminated: np.ndarray) -> Transitions:
    b = len(actions[0])
    dims = int(maddpg.obs_offsets[-1])
    return Transitions(
        obs=rng.normal(size=(b, dims)).astype(np.float32),
        actions=np.concatenate([np.eye(5, dtype=np.float32)[a] for a in actions], axis=1),
        rewards=rng.normal(size=(b, 3)).astype(np.float32),
        next_obs=rng.normal(size=(b, dims)).astype(np.float32),
        terminated=terminated, truncated=np.zeros((b, 3), dtype=bool),
    )


def test_td_target_takes_every_next_action_from_the_target_actors() -> None:
    maddpg = MADDPG(MADDPGConfig(), handle("mpe/simple_spread"), seed=1)
    with torch.no_grad():  # online actors now differ from their targets
        for actor in maddpg.actors:
            for p in actor.parameters():
                p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(7)))
    rng = np.random.default_rng(0)
    b = 64
    next_obs = torch.from_numpy(rng.normal(size=(b, int(maddpg.obs_offsets[-1]))).astype(np.float32))
    parts = maddpg._split(next_obs, maddpg.obs_offsets)
    target_greedy = [maddpg.target_actors[j](parts[j]).argmax(dim=1).numpy() for j in range(3)]
    online_greedy = [maddpg.actors[j](parts[j]).argmax(dim=1).numpy() for j in range(3)]
    stored = [(g + 1) % 5 for g in target_greedy]  # replayed actions that are never the target actors' choice
    terminated = np.zeros((b, 3), dtype=bool)
    terminated[::4, 1] = True
    batch = dataclasses.replace(_batch(maddpg, stored, rng, terminated), next_obs=next_obs.numpy())

    def expected(i: int, next_actions: list[np.ndarray]) -> np.ndarray:
        a = torch.from_numpy(np.concatenate([np.eye(5, dtype=np.float32)[x] for x in next_actions], axis=1))
        with torch.no_grad():
            q = maddpg.q_values(i, next_obs, a, target=True).numpy()
        return batch.rewards[:, i] + 0.95 * (1.0 - batch.terminated[:, i]) * q

    assert any((t != o).any() for t, o in zip(target_greedy, online_greedy))
    for i in range(3):
        y = maddpg.td_targets(i, batch).numpy()
        np.testing.assert_allclose(y, expected(i, target_greedy), rtol=1e-5, atol=1e-5)
        assert not np.allclose(y, expected(i, stored), atol=1e-4)  # stored actions are not the target's
        assert not np.allclose(y, expected(i, online_greedy), atol=1e-4)  # nor the online actors'
    np.testing.assert_allclose(maddpg.td_targets(1, batch).numpy()[::4], batch.rewards[::4, 1], atol=1e-6)


def test_rows_are_aligned_by_episode_keys_not_by_order() -> None:
    def part(order: np.ndarray, value: float) -> Transitions:
        n = len(order)
        return Transitions(
            obs=np.stack([order, order], axis=1).astype(np.float32), actions=order.astype(np.int64),
            rewards=np.full(n, value), next_obs=np.zeros((n, 2), dtype=np.float32),
            terminated=np.zeros(n, dtype=bool), truncated=np.zeros(n, dtype=bool),
            info={ENV_INDEX: order % 2, EPISODE_ID: order % 2, EPISODE_STEP: order // 2},
        )

    a = part(np.arange(6), 1.0)
    b = part(np.array([5, 3, 1, 0, 2]), 2.0)  # shuffled and missing row 4
    aligned, left = align_agents({"a": a, "b": b}, ["a", "b"])
    assert np.array_equal(aligned["a"].actions, [0, 1, 2, 3, 5])
    assert np.array_equal(aligned["a"].actions, aligned["b"].actions)
    assert list(left) == ["a"] and np.array_equal(left["a"].actions, [4])


def test_state_dict_round_trip_resumes_exactly(tmp_path, train_joint, check_joint_resume) -> None:
    small = {"batch_size": 32, "learning_starts": 100, "train_frequency": 20}
    trainer = train_joint(tmp_path, "maddpg", "mpe/simple_spread", small, 400)
    original: MADDPG = trainer.learners
    copy = MADDPG(MADDPGConfig(**small), original.game, seed=99)
    check_joint_resume(original, copy, params, 30)
    # The policies act identically after the resume too (same rng in, same actions out).
    obs = np.random.default_rng(0).normal(size=(5, 18)).astype(np.float32)
    for agent in original.agents:
        x = original.policies(True)[agent].act(obs, rng=np.random.default_rng(1))
        y = copy.policies(True)[agent].act(obs, rng=np.random.default_rng(1))
        assert np.array_equal(x, y)


def test_same_seed_same_result_and_other_seed_differs(tmp_path, train_joint) -> None:
    small = {"batch_size": 32, "learning_starts": 100, "train_frequency": 20}
    runs = [train_joint(tmp_path, "maddpg", "mpe/simple_spread", small, 300, seed=s, name=f"r{k}") for k, s in enumerate((3, 3, 4))]
    a, b, c = (params(r.learners) for r in runs)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not all(torch.equal(x, y) for x, y in zip(a, c))


def test_ddpg_baseline_shared_parameters_and_continuous_actions(tmp_path, train_joint) -> None:
    game = handle("mpe/simple_speaker_listener")
    ddpg = MADDPG(MADDPGConfig(centralized_critic=False), game, seed=0)
    assert ddpg.critics[0][0].in_features == 3 + 3 and ddpg.critics[1][0].in_features == 11 + 5
    central = MADDPG(MADDPGConfig(), game, seed=0)
    assert central.critics[0][0].in_features == 3 + 11 + 3 + 5
    with pytest.raises(ConfigError, match=r"^train\.trainer_config\.shared_parameters: maddpg shares one actor and one critic"):
        MADDPG(MADDPGConfig(shared_parameters=True), game, seed=0)
    shared = MADDPG(MADDPGConfig(shared_parameters=True), handle("mpe/simple_spread"), seed=0)
    assert shared.actors[0] is shared.actors[2] and shared.actors[0][0].in_features == 18 + 3
    trainer = train_joint(tmp_path, "maddpg", "mpe/simple_spread?continuous_actions=true",
                          {"batch_size": 32, "learning_starts": 100, "train_frequency": 20}, 300, name="cont")
    maddpg = trainer.learners
    assert maddpg.num_gradient_steps > 0 and not any(maddpg.discrete.values())
    actions = maddpg.policies(True)["agent_0"].act(np.zeros((4, 18), dtype=np.float32), rng=np.random.default_rng(0))
    assert actions.dtype == np.float32 and actions.shape == (4, 5) and actions.min() >= 0.0 and actions.max() <= 1.0
    with pytest.raises(ConfigError, match=r"^maddpg\.gumbel_temperature: expected a value > 0\.0"):
        dataclasses.replace(MADDPGConfig(), gumbel_temperature=0.0)
    from marl.ctde.registry import trainer_config

    with pytest.raises(ConfigError, match=r"^train\.trainer_config\.tau: expected a value <= 1\.0, got 2"):
        trainer_config("maddpg", {"tau": 2}, "train")
    recipe = trainer_config("maddpg", {"hidden_sizes": [32]}, "train")
    assert recipe.hidden_sizes == (32,) and (recipe.batch_size, recipe.gamma, recipe.tau) == (1024, 0.95, 0.01)
