"""QMIX / VDN: monotonic mixer, VDN is the sum, episode assembly, a one-step coordination game, resume, seeds."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl.collector import VectorCollector
from marl.ctde.qmix import QMIX, QMIXConfig, QMixer, VDNMixer
from marl.errors import ConfigError

torch.set_num_threads(1)


def params(q: QMIX) -> list[torch.Tensor]:
    return [p.detach().clone() for m in (q.agent_net, q.mixer, q.target_agent_net, q.target_mixer) for p in m.state_dict().values()]


def test_qmix_mixer_is_monotonic_in_every_agent_value() -> None:
    mixer = QMixer(3, 10, 8, 16, torch.Generator().manual_seed(0))
    rng = torch.Generator().manual_seed(1)
    q = (torch.randn(256, 3, generator=rng) * 5).requires_grad_(True)
    state = torch.randn(256, 10, generator=rng) * 3
    mixer(q, state).sum().backward()
    assert (q.grad >= 0).all() and (q.grad > 0).any()
    # Raising one agent's value never lowers Q_tot, whatever the state.
    with torch.no_grad():
        bumped = q.detach().clone()
        bumped[:, 1] += 2.0
        assert (mixer(bumped, state) >= mixer(q.detach(), state) - 1e-6).all()


def test_vdn_is_the_sum() -> None:
    q = torch.randn(4, 7, 3)
    assert torch.equal(VDNMixer()(q, torch.zeros(4, 7, 9)), q.sum(dim=-1))


def test_episodes_are_assembled_in_order_from_aligned_rows(tmp_path, train_joint) -> None:
    trainer = train_joint(tmp_path, "qmix", "mpe/simple_spread", {"learning_starts": 10000}, 4 * 60)
    qmix: QMIX = trainer.learners
    assert len(qmix.replay) == 4 * 2  # two finished 25-step episodes per copy; the third is open
    data = qmix.replay.data
    assert np.all(data["valid"][:8].sum(axis=1) == 25)
    assert np.allclose(data["obs"][:8, 1:], data["next_obs"][:8, :-1])  # step t+1 starts where step t ended
    assert np.all(data["terminated"][:8] == 0)  # MPE truncates: those steps bootstrap
    with pytest.raises(ConfigError, match=r"^qmix\.mixer: unknown value 'sum' \(choose from qmix, vdn\)"):
        QMIXConfig(mixer="sum")


@pytest.mark.parametrize("mixer", ["qmix", "vdn"])
def test_learns_a_one_step_coordination_game(tmp_path, mixer: str, train_joint) -> None:
    config = {"mixer": mixer, "batch_size": 32, "learning_starts": 32, "train_frequency": 4, "epsilon_anneal_steps": 500,
              "target_update_interval": 20, "learning_rate": 5e-3}
    trainer = train_joint(tmp_path, "qmix", "matrix/coordination", config, 1500, eval_episodes=10)
    assert trainer.last_eval["eval/mean_return"] == 1.0
    qmix: QMIX = trainer.learners
    obs = torch.zeros(1, 2, 4)
    with torch.no_grad():
        q = qmix.agent_q(obs)[0]  # [N, A]
        greedy = q.argmax(dim=-1)
        q_tot = qmix.mix(q.gather(-1, greedy[:, None]).T, obs.flatten(start_dim=-2))
    assert greedy[0] == greedy[1] and abs(float(q_tot) - 1.0) < 0.15  # Q_tot of the coordinated action ≈ its payoff


def test_state_dict_round_trip_and_seeds(tmp_path, train_joint, check_joint_resume) -> None:
    small = {"batch_size": 4, "learning_starts": 4, "train_frequency": 20}
    a = train_joint(tmp_path, "qmix", "mpe/simple_spread", small, 300, seed=2, name="a").learners
    b = train_joint(tmp_path, "qmix", "mpe/simple_spread", small, 300, seed=2, name="b").learners
    c = train_joint(tmp_path, "qmix", "mpe/simple_spread", small, 300, seed=3, name="c").learners
    assert a.num_gradient_steps > 0
    assert all(torch.equal(x, y) for x, y in zip(params(a), params(b)))
    assert not all(torch.equal(x, y) for x, y in zip(params(a), params(c)))
    copy = QMIX(QMIXConfig(**small), a.game, seed=9)
    check_joint_resume(a, copy, params, 30)
    assert len(a.replay) == len(copy.replay)


def test_recurrent_learns_a_one_step_coordination_game(tmp_path, train_joint) -> None:
    config = {"recurrent": True, "rnn_hidden_dim": 32, "batch_size": 32, "learning_starts": 32, "train_frequency": 4,
              "epsilon_anneal_steps": 500, "target_update_interval": 20, "learning_rate": 5e-3}
    trainer = train_joint(tmp_path, "qmix", "matrix/coordination", config, 1500, eval_episodes=10)
    assert trainer.last_eval["eval/mean_return"] == 1.0


def test_recurrent_acting_matches_the_training_unroll(tmp_path, train_joint) -> None:
    """The Q-values the acting policy computes step by step (the collector carrying its hidden states)
    are those of the training unroll over the stored episode; a policy that restarted its state at
    every step, or never at an episode's start, would differ."""
    from marl.ctde.qmix import RecurrentQMIXPolicy

    trainer = train_joint(tmp_path, "qmix", "mpe/simple_spread", {"recurrent": True, "learning_starts": 10**6}, 4 * 50)
    qmix: QMIX = trainer.learners
    policy = qmix.policies(explore=False)["agent_0"].inner
    assert isinstance(policy, RecurrentQMIXPolicy)
    seen: list[tuple[np.ndarray, list]] = []
    original = policy.act_recurrent

    def recording(obs, legal_mask, states, *, rng):
        actions, new_states = original(obs, legal_mask, states, rng=rng)
        seen.append((obs.copy(), [None if s is None else s.copy() for s in states], actions))
        return actions, new_states

    policy.act_recurrent = recording
    collector = VectorCollector(qmix.game.make_env, 2, 5)
    policies = qmix.policies(explore=False)
    collector.collect(policies, 30)  # one whole 25-step episode per copy and 5 steps of the next
    assert all(s is None for s in seen[0][1]) and all(s is None for s in seen[25][1])  # fresh at both starts
    assert all(s is not None for s in seen[1][1]) and all(s is not None for s in seen[26][1])
    # Replay copy 0's first episode through the training unroll: same greedy actions at every step.
    n = len(qmix.agents)
    obs = torch.from_numpy(np.stack([seen[t][0][:n, : qmix.obs_dim] for t in range(25)]))[None]  # [1, T, N, D]
    with torch.no_grad():
        q, _ = qmix.episode_q(obs, obs)
    unrolled = q[0].argmax(dim=-1).numpy()  # [T, N]
    acted = np.stack([seen[t][2][:n] for t in range(25)])  # rows of copy 0 come first in each call
    np.testing.assert_array_equal(unrolled, acted)
    # A new policy object mid-episode (new weights) keeps the carried states.
    collector.collect(qmix.policies(explore=False), 1)


def test_recurrent_policy_refuses_stateless_act_and_round_trips(tmp_path, train_joint, check_joint_resume) -> None:
    from marl.errors import MarlError

    small = {"recurrent": True, "rnn_hidden_dim": 16, "batch_size": 4, "learning_starts": 4, "train_frequency": 20}
    a = train_joint(tmp_path, "qmix", "mpe/simple_spread", small, 300, seed=2, name="a").learners
    b = train_joint(tmp_path, "qmix", "mpe/simple_spread", small, 300, seed=2, name="b").learners
    assert a.num_gradient_steps > 0
    assert all(torch.equal(x, y) for x, y in zip(params(a), params(b)))
    check_joint_resume(a, QMIX(QMIXConfig(**small), a.game, seed=9), params, 30)
    with pytest.raises(MarlError, match="memory"):
        a.policies()["agent_0"].inner.act(np.zeros((1, a.obs_dim + 3), np.float32), rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r"^qmix\.recurrent: expected bool"):
        QMIXConfig(recurrent="yes")


def _spread_batch(q: QMIX, steps: int = 30) -> dict:
    return VectorCollector(q.game.make_env, 4, 3).collect(q.policies(explore=True), steps)


def test_soft_target_updates_move_the_targets_by_tau_after_every_gradient_step(tmp_path, train_joint) -> None:
    base = train_joint(tmp_path, "qmix", "mpe/simple_spread", {"learning_starts": 10000}, 4).learners
    q = QMIX(QMIXConfig(batch_size=4, target_tau=0.25), base.game, seed=0)
    vdn = QMIX(QMIXConfig(batch_size=4, target_tau=0.25, mixer="vdn"), base.game, seed=0)
    vdn.observe(_spread_batch(vdn))
    vdn._gradient_step()  # a parameterless mixer has no target to move
    q.observe(_spread_batch(q))
    targets = [m for m in (q.target_agent_net, q.target_mixer)]
    before = [p.detach().clone() for m in targets for p in m.parameters()]
    q._gradient_step()
    online = [p.detach() for m in (q.agent_net, q.mixer) for p in m.parameters()]
    after = [p.detach() for m in targets for p in m.parameters()]
    for old, new, theta in zip(before, after, online):
        torch.testing.assert_close(new, old + 0.25 * (theta - old))
    assert not all(torch.equal(old, new) for old, new in zip(before, after))
    with pytest.raises(ConfigError, match=r"^qmix\.target_tau: expected a value > 0\.0"):
        QMIXConfig(target_tau=0.0)


def test_standardized_rewards_make_learning_invariant_to_an_affine_reward_change(tmp_path, train_joint) -> None:
    import dataclasses

    base = train_joint(tmp_path, "qmix", "mpe/simple_spread", {"learning_starts": 10000}, 4).learners
    batch = _spread_batch(base)
    scaled = {a: dataclasses.replace(t, rewards=10.0 * np.asarray(t.rewards) + 3.0) for a, t in batch.items()}

    def trained(standardize: bool, data: dict) -> QMIX:
        q = QMIX(QMIXConfig(batch_size=4, standardize_rewards=standardize, learning_rate=1e-3), base.game, seed=0)
        q.observe(data)
        for _ in range(5):
            q._gradient_step()
        return q

    a, b = trained(True, batch), trained(True, scaled)
    team = np.mean([np.asarray(t.rewards) for t in batch.values()], axis=0)[:100]  # steps 0-24 of the 4 copies: the 4 episodes that ended
    assert a.reward_stats.count == 100 and a.reward_stats.mean == pytest.approx(float(team.mean()))
    assert b.reward_stats.mean == pytest.approx(10.0 * float(team.mean()) + 3.0)
    for x, y in zip(params(a), params(b)):
        torch.testing.assert_close(x, y, rtol=1e-4, atol=1e-5)
    # Without standardisation the same change of rewards changes what is learned.
    c, d = trained(False, batch), trained(False, scaled)
    assert not all(torch.allclose(x, y, atol=1e-3) for x, y in zip(params(c), params(d)))
    restored = QMIX(QMIXConfig(batch_size=4, standardize_rewards=True), base.game, seed=5)
    restored.load_state_dict(a.state_dict())
    assert restored.reward_stats.state_dict() == a.reward_stats.state_dict()


def test_feature_stats_match_numpy_and_normalise_with_a_clip() -> None:
    from marl.ctde.qmix import FeatureStats

    rows = np.random.default_rng(0).normal(loc=[1.0, -3.0, 0.0], scale=[0.5, 2.0, 10.0], size=(300, 3))
    stats = FeatureStats(3)
    x = torch.tensor([[2.0, 4.0, -1.0]])
    assert torch.equal(stats.normalize(x, 5.0), x)  # identity before any data
    for part in np.array_split(rows, 7):
        stats.update(part)
    np.testing.assert_allclose(stats.mean, rows.mean(axis=0))
    np.testing.assert_allclose(np.sqrt(stats.m2 / stats.count), rows.std(axis=0))
    expected = np.clip((x.numpy() - rows.mean(axis=0)) / rows.std(axis=0), -1.5, 1.5)
    np.testing.assert_allclose(stats.normalize(x, 1.5).numpy(), expected, rtol=1e-5)
    assert float(stats.normalize(torch.tensor([[1e6, 0.0, 0.0]]), 1.5)[0, 0]) == 1.5


def test_normalize_state_feeds_the_mixer_standardised_clipped_states(tmp_path, train_joint) -> None:
    base = train_joint(tmp_path, "qmix", "mpe/simple_spread", {"learning_starts": 10000}, 4).learners
    q = QMIX(QMIXConfig(batch_size=4, normalize_state=True, state_clip=2.0), base.game, seed=0)
    batch = _spread_batch(q)
    q.observe(batch)
    states = np.concatenate([np.asarray(batch[a].obs) for a in q.agents], axis=1)[:100]  # the 4 stored episodes
    assert q.state_stats.count == 100
    np.testing.assert_allclose(q.state_stats.mean, states.mean(axis=0), rtol=1e-5, atol=1e-6)
    state = torch.from_numpy(states[:7].astype(np.float32)) * 50.0
    values = torch.randn(7, 3, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        inside = ((state - torch.from_numpy(states.mean(axis=0)).float()) / torch.from_numpy(np.maximum(states.std(axis=0), 1e-4)).float()).clamp(-2, 2)
        torch.testing.assert_close(q.mix(values, state), q.mixer(values, inside), rtol=1e-4, atol=1e-4)
        assert not torch.allclose(q.mix(values, state), q.mixer(values, state))
    q._gradient_step()
    # A state without the statistics (a trainer that never used them) loads with empty ones.
    old = q.state_dict()
    del old["reward_stats"], old["state_stats"]
    restored = QMIX(QMIXConfig(batch_size=4, normalize_state=True), base.game, seed=1)
    restored.load_state_dict(old)
    assert restored.state_stats.count == 0 and restored.reward_stats.count == 0
    with pytest.raises(ConfigError, match=r"^qmix\.state_clip: expected a value > 0\.0"):
        QMIXConfig(state_clip=0)


def _lambda_return(rewards, terminated, values, length, gamma, lam) -> list[float]:
    """The forward-view λ-return of one episode, summing its n-step returns with weights (1 − λ)λ^(n−1)."""
    out = []
    for t in range(length):
        total, weight = 0.0, 1.0
        for n in range(1, length - t + 1):
            end = t + n - 1  # the n-step return bootstraps from values[end] (the value of the state after step end)
            ret = sum(gamma ** k * rewards[t + k] for k in range(n))
            ret += gamma ** n * (1.0 - terminated[end]) * values[end]
            last = end == length - 1
            share = weight if last else weight * (1.0 - lam)  # the last n-step return takes the remaining weight
            total += share * ret
            weight *= lam
        out.append(total)
    return out


def test_td_lambda_targets_are_the_forward_view_lambda_returns_of_each_episode(tmp_path, train_joint) -> None:
    base = train_joint(tmp_path, "qmix", "mpe/simple_spread", {"learning_starts": 10000}, 4).learners
    gen = torch.Generator().manual_seed(1)
    reward, target = torch.randn(3, 6, generator=gen), torch.randn(3, 6, generator=gen)
    valid = torch.tensor([[1.0] * 6, [1.0] * 4 + [0.0] * 2, [1.0] * 3 + [0.0] * 3])
    terminated = torch.zeros(3, 6)
    terminated[1, 3] = 1.0  # episode 1 ends by termination, episode 0 and 2 by truncation (they bootstrap)
    for lam in (0.0, 0.6, 1.0):
        q = QMIX(QMIXConfig(gamma=0.9, td_lambda=lam), base.game, seed=0)
        y = q.td_targets(reward, terminated, target, valid)
        for b, length in enumerate((6, 4, 3)):
            expected = _lambda_return(reward[b].tolist(), terminated[b].tolist(), target[b].tolist(), length, 0.9, lam)
            np.testing.assert_allclose(y[b, :length].numpy(), expected, rtol=1e-5, atol=1e-6)
    one_step = reward + 0.9 * (1.0 - terminated) * target
    torch.testing.assert_close(QMIX(QMIXConfig(gamma=0.9), base.game, seed=0).td_targets(reward, terminated, target, valid), one_step)
    with pytest.raises(ConfigError, match=r"^qmix\.td_lambda: expected a value <= 1\.0"):
        QMIXConfig(td_lambda=1.5)
