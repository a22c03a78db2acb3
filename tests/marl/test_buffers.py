"""marl.buffers: replay ring, sum-tree prioritised replay (A13.154), n-step returns (A13.155), GAE (A13.172)."""

from __future__ import annotations

import numpy as np
import pytest

from marl.buffers import (
    NStepAccumulator,
    PrioritizedReplayBuffer,
    ReplayBuffer,
    SumTree,
    concat_transitions,
    gae,
    index_transitions,
)
from marl.core import Transitions
from marl.errors import CheckpointError, ConfigError


def make(n: int, *, start: int = 0, env: int = 0, episode: int = 0, rewards=None, terminated=None, truncated=None,
         mask: bool = False) -> Transitions:
    """n transitions whose obs are start, start+1, ... (so every row is identifiable)."""
    ids = np.arange(start, start + n)
    return Transitions(
        obs=ids[:, None].astype(np.float32).repeat(2, axis=1),
        actions=ids % 3,
        rewards=np.asarray(rewards if rewards is not None else ids, dtype=np.float32),
        next_obs=(ids + 1)[:, None].astype(np.float32).repeat(2, axis=1),
        terminated=np.asarray(terminated if terminated is not None else np.zeros(n), dtype=bool),
        truncated=np.asarray(truncated if truncated is not None else np.zeros(n), dtype=bool),
        legal_mask=np.ones((n, 3), dtype=np.int8) if mask else None,
        next_legal_mask=np.ones((n, 3), dtype=np.int8) if mask else None,
        info={"env_index": np.full(n, env, dtype=np.int64), "episode_id": np.full(n, episode, dtype=np.int64)},
    )


# --- uniform replay ----------------------------------------------------------------------------


def test_replay_ring_overwrites_the_oldest_and_samples_copies() -> None:
    buffer = ReplayBuffer(5)
    np.testing.assert_array_equal(buffer.add(make(3)), [0, 1, 2])
    np.testing.assert_array_equal(buffer.add(make(4, start=3)), [3, 4, 0, 1])
    assert len(buffer) == 5
    stored = buffer.get(np.arange(5))
    np.testing.assert_array_equal(stored.obs[:, 0], [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(stored.rewards, [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(stored.info["env_index"], 0)
    batch = buffer.sample(64, np.random.default_rng(0))
    assert set(batch.obs[:, 0].tolist()) == {2.0, 3.0, 4.0, 5.0, 6.0}
    np.testing.assert_array_equal(batch.next_obs[:, 0], batch.obs[:, 0] + 1)  # rows stay whole
    batch.obs[:] = -1  # a sampled batch is a copy
    assert buffer.get(np.arange(5)).obs.min() >= 2
    # A batch larger than the capacity keeps its last rows.
    big = ReplayBuffer(3)
    big.add(make(7))
    np.testing.assert_array_equal(np.sort(big.get(np.arange(3)).rewards), [4, 5, 6])


def test_replay_state_dict_resumes_exactly() -> None:
    buffer = ReplayBuffer(8)
    buffer.add(make(6, mask=True))
    restored = ReplayBuffer(8)
    restored.load_state_dict(buffer.state_dict())
    a = buffer.sample(10, np.random.default_rng(3))
    b = restored.sample(10, np.random.default_rng(3))
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.legal_mask, b.legal_mask)
    # Writing continues at the same position.
    np.testing.assert_array_equal(buffer.add(make(3, start=6, mask=True)), restored.add(make(3, start=6, mask=True)))
    with pytest.raises(CheckpointError, match="capacity"):
        ReplayBuffer(4).load_state_dict(buffer.state_dict())


def test_replay_rejects_mismatched_batches() -> None:
    buffer = ReplayBuffer(4)
    buffer.add(make(2))
    with pytest.raises(ConfigError, match="do not match"):
        buffer.add(make(2, mask=True))
    with pytest.raises(ConfigError, match="empty"):
        ReplayBuffer(2).sample(1, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="capacity"):
        ReplayBuffer(0)


# --- prioritised replay ------------------------------------------------------------------------


def test_sum_tree_prefix_search_and_min() -> None:
    tree = SumTree(5)
    tree.update(np.arange(5), np.array([1.0, 0.0, 2.0, 3.0, 4.0]))
    assert tree.total == 10.0 and tree.min == 0.0
    # Leaf i owns the prefix interval [sum(leaves[:i]), sum(leaves[:i+1])); leaf 1 (zero) owns nothing.
    found = tree.find(np.array([0.0, 0.99, 1.0, 2.99, 3.0, 5.99, 6.0, 9.99]))
    np.testing.assert_array_equal(found, [0, 0, 2, 2, 3, 3, 4, 4])
    tree.update(np.array([4, 4]), np.array([7.0, 0.5]))  # the last value of a repeated index wins
    assert tree.total == pytest.approx(6.5)


@pytest.mark.parametrize("alpha", [1.0, 0.5])
def test_prioritized_sampling_frequencies_follow_priorities_to_the_alpha(alpha: float) -> None:
    buffer = PrioritizedReplayBuffer(8, alpha=alpha, epsilon=1e-9)
    buffer.add(make(4))
    raw = np.array([1.0, 2.0, 3.0, 4.0])
    buffer.update_priorities(np.arange(4), raw)
    rng = np.random.default_rng(0)
    counts = np.zeros(4)
    for _ in range(200):
        counts += np.bincount(buffer.sample(500, rng).info["indices"], minlength=4)
    expected = raw**alpha / (raw**alpha).sum()
    np.testing.assert_allclose(counts / counts.sum(), expected, atol=0.006)
    np.testing.assert_allclose(buffer.probabilities(np.arange(4)), expected, rtol=1e-6)


def test_importance_weights_are_n_p_to_minus_beta_normalised_by_the_largest() -> None:
    buffer = PrioritizedReplayBuffer(16, alpha=1.0, epsilon=1e-12)
    buffer.add(make(4))
    buffer.update_priorities(np.arange(4), np.array([1.0, 2.0, 4.0, 8.0]))
    batch = buffer.sample(400, np.random.default_rng(1), beta=0.5)
    n, probs = 4, np.array([1.0, 2.0, 4.0, 8.0]) / 15.0
    raw_weights = (n * probs) ** -0.5
    expected = raw_weights / raw_weights.max()
    np.testing.assert_allclose(batch.info["weights"], expected[batch.info["indices"]], rtol=1e-5)
    assert batch.info["weights"].max() <= 1.0
    np.testing.assert_allclose(expected, [1.0, 2**-0.5, 0.5, 8**-0.5])


def test_new_transitions_enter_at_the_largest_priority_and_batches_are_never_written() -> None:
    buffer = PrioritizedReplayBuffer(8, alpha=1.0, epsilon=0.0 + 1e-12)
    buffer.add(make(2))
    batch = buffer.sample(4, np.random.default_rng(0))
    weights_before = batch.info["weights"].copy()
    buffer.update_priorities(np.array([0, 1]), np.array([5.0, 0.5]))
    buffer.add(make(1, start=2))
    np.testing.assert_array_equal(batch.info["weights"], weights_before)  # the buffer kept its hands off
    np.testing.assert_allclose(buffer.probabilities(np.arange(3)), np.array([5.0, 0.5, 5.0]) / 10.5)
    with pytest.raises(ConfigError, match="non-negative"):
        buffer.update_priorities(np.array([0]), np.array([-1.0]))
    with pytest.raises(ConfigError, match="lie in"):
        buffer.update_priorities(np.array([7]), np.array([1.0]))


def test_prioritized_state_dict_round_trip_samples_identically() -> None:
    buffer = PrioritizedReplayBuffer(8, alpha=0.7)
    buffer.add(make(5))
    buffer.update_priorities(np.arange(5), np.array([0.1, 3.0, 0.2, 1.0, 7.0]))
    restored = PrioritizedReplayBuffer(8, alpha=0.7)
    restored.load_state_dict(buffer.state_dict())
    a = buffer.sample(32, np.random.default_rng(4), beta=0.6)
    b = restored.sample(32, np.random.default_rng(4), beta=0.6)
    np.testing.assert_array_equal(a.info["indices"], b.info["indices"])
    np.testing.assert_allclose(a.info["weights"], b.info["weights"])
    with pytest.raises(CheckpointError, match="alpha"):
        PrioritizedReplayBuffer(8, alpha=0.5).load_state_dict(buffer.state_dict())


# --- n-step returns ----------------------------------------------------------------------------


def test_n_step_returns_with_a_termination_and_a_truncation() -> None:
    # One stream: episode 0 = steps 0..2 (terminated at 2), episode 1 = steps 3..4 (truncated at 4).
    rewards = [1.0, 2.0, 3.0, 4.0, 5.0]
    steps = concat_transitions([
        make(3, rewards=rewards[:3], terminated=[0, 0, 1], episode=0),
        make(2, start=3, rewards=rewards[3:], truncated=[0, 1], episode=1),
    ])
    out = NStepAccumulator(n=2, gamma=0.5).add(steps)
    np.testing.assert_array_equal(out.obs[:, 0], [0, 1, 2, 3, 4])  # each start step once, in order
    np.testing.assert_allclose(out.rewards, [1 + 0.5 * 2, 2 + 0.5 * 3, 3, 4 + 0.5 * 5, 5])
    # next_obs is where the bootstrap would come from: 2 steps on, or the episode's last next_obs.
    np.testing.assert_array_equal(out.next_obs[:, 0], [2, 3, 3, 5, 5])
    np.testing.assert_array_equal(out.terminated, [False, True, True, False, False])
    np.testing.assert_array_equal(out.truncated, [False, False, False, True, True])
    np.testing.assert_allclose(out.info["discount"], [0.25, 0.25, 0.5, 0.25, 0.5])
    np.testing.assert_array_equal(out.info["nsteps"], [2, 2, 1, 2, 1])
    np.testing.assert_array_equal(out.actions, [0, 1, 2, 0, 1])  # the first step's action


def test_n_step_streams_are_kept_apart_and_pending_steps_survive_calls_and_checkpoints() -> None:
    acc = NStepAccumulator(n=3, gamma=1.0)
    # Two env copies interleaved row by row: env 0 rewards 1, 2, 3, 4; env 1 rewards 10, 20, 30, 40.
    a = make(4, rewards=[1, 2, 3, 4], env=0)
    b = make(4, start=100, rewards=[10, 20, 30, 40], env=1)
    order = np.array([0, 4, 1, 5, 2, 6, 3, 7])
    both = concat_transitions([a, b])
    mixed = index_transitions(both, order)
    first = acc.add(index_transitions(mixed, np.arange(5)))  # env 0 has 3 steps, env 1 has 2
    np.testing.assert_allclose(first.rewards, [6])
    restored = NStepAccumulator(n=3, gamma=1.0)
    restored.load_state_dict(acc.state_dict())
    rest = index_transitions(mixed, np.arange(5, 8))
    second, second_restored = acc.add(rest), restored.add(rest)
    np.testing.assert_allclose(second.rewards, [60, 9, 90])
    np.testing.assert_allclose(second_restored.rewards, second.rewards)
    # flush emits what is pending as cuts (bootstrapping from each stream's last next_obs).
    flushed = acc.flush()
    # env 0 still holds steps 2, 3 (3 + 4 and 4); env 1 steps 2, 3 (30 + 40 and 40).
    np.testing.assert_allclose(np.sort(flushed.rewards), [4, 7, 40, 70])
    assert not flushed.terminated.any() and not flushed.truncated.any()
    np.testing.assert_array_equal(np.sort(flushed.info["nsteps"]), [1, 1, 2, 2])
    assert len(acc.flush()) == 0


def test_n_step_episode_change_without_a_flag_cuts_the_stream() -> None:
    acc = NStepAccumulator(n=3, gamma=0.5)
    out = acc.add(concat_transitions([make(2, rewards=[1, 1], episode=7), make(1, start=10, rewards=[5], episode=8)]))
    np.testing.assert_allclose(out.rewards, [1.5, 1.0])  # episode 7's two steps, cut, nothing from episode 8
    np.testing.assert_array_equal(out.next_obs[:, 0], [2, 2])
    np.testing.assert_allclose(out.info["discount"], [0.25, 0.5])


# --- GAE ---------------------------------------------------------------------------------------

# A hand-computed example, γ = 0.9, λ = 0.8 (γλ = 0.72). Episode A: rows 0-2, terminated at 2;
# episode B: rows 3-4, truncated at 4 (so row 4 bootstraps from V(next_obs) = 0.7).
#   δ0 = 1 + 0.9·0.4 − 0.5 = 0.86      δ1 = 0 + 0.9·0.3 − 0.4 = −0.13    δ2 = 2 − 0.3 = 1.7
#   δ3 = 1 + 0.9·0.6 − 0.2 = 1.34      δ4 = 3 + 0.9·0.7 − 0.6 = 3.03
#   Â4 = 3.03   Â3 = 1.34 + 0.72·3.03 = 3.5216   Â2 = 1.7   Â1 = −0.13 + 0.72·1.7 = 1.094
#   Â0 = 0.86 + 0.72·1.094 = 1.64768
REWARDS = np.array([1.0, 0.0, 2.0, 1.0, 3.0])
VALUES = np.array([0.5, 0.4, 0.3, 0.2, 0.6])
NEXT_VALUES = np.array([0.4, 0.3, 9.0, 0.6, 0.7])  # 9.0 follows a termination and must be ignored
TERMINATED = np.array([False, False, True, False, False])
TRUNCATED = np.array([False, False, False, False, True])
EPISODES = np.array([0, 0, 0, 1, 1])
ADVANTAGES = np.array([1.64768, 1.094, 1.7, 3.5216, 3.03])


def test_gae_matches_the_hand_computed_example() -> None:
    advantages, returns = gae(REWARDS, VALUES, NEXT_VALUES, TERMINATED, TRUNCATED, gamma=0.9, gae_lambda=0.8)
    np.testing.assert_allclose(advantages, ADVANTAGES, rtol=1e-12)
    np.testing.assert_allclose(returns, ADVANTAGES + VALUES, rtol=1e-12)
    # Were row 4 terminated instead of truncated it would not bootstrap: Â4 = 3 − 0.6.
    advantages, _ = gae(REWARDS, VALUES, NEXT_VALUES, TERMINATED | TRUNCATED, np.zeros(5, bool), gamma=0.9, gae_lambda=0.8)
    assert advantages[4] == pytest.approx(2.4)


def test_gae_handles_interleaved_streams_and_unflagged_episode_changes() -> None:
    # Stream 1 is stream 0 with rewards doubled; rows alternate between the two.
    rewards = np.stack([REWARDS, 2 * REWARDS], axis=1).reshape(-1)
    stack = lambda x: np.stack([x, x], axis=1).reshape(-1)  # noqa: E731
    streams = np.tile([0, 1], 5)
    advantages, _ = gae(rewards, stack(VALUES), stack(NEXT_VALUES), stack(TERMINATED), stack(TRUNCATED),
                        gamma=0.9, gae_lambda=0.8, streams=streams)
    np.testing.assert_allclose(advantages[streams == 0], ADVANTAGES, rtol=1e-12)
    expected_1, _ = gae(2 * REWARDS, VALUES, NEXT_VALUES, TERMINATED, TRUNCATED, gamma=0.9, gae_lambda=0.8)
    np.testing.assert_allclose(advantages[streams == 1], expected_1, rtol=1e-12)
    # Dropping the termination flag but keeping episode ids still cuts the trace at row 2.
    advantages, _ = gae(REWARDS, VALUES, NEXT_VALUES, np.zeros(5, bool), TRUNCATED, gamma=0.9, gae_lambda=0.8,
                        episodes=EPISODES)
    assert advantages[2] == pytest.approx(2 + 0.9 * 9.0 - 0.3)  # bootstraps (no flag) but does not continue
    np.testing.assert_allclose(advantages[3:], ADVANTAGES[3:])


def test_gae_lambda_one_is_the_monte_carlo_advantage() -> None:
    rewards = np.array([1.0, 2.0, 3.0])
    values = np.array([0.3, 0.2, 0.1])
    next_values = np.array([0.2, 0.1, 0.0])  # V(s_{t+1}), so the TD errors telescope
    advantages, returns = gae(rewards, values, next_values, np.array([0, 0, 1], bool), np.zeros(3, bool),
                              gamma=0.5, gae_lambda=1.0)
    np.testing.assert_allclose(returns, [1 + 0.5 * 2 + 0.25 * 3, 2 + 0.5 * 3, 3])
    np.testing.assert_allclose(advantages, returns - values)
