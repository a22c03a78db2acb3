"""marl.learners.recurrent_ppo: stored states, the sequences of truncated BPTT, agreement of the update's
unroll with collection, state dicts, Box actions, shared learners, and a memory task feed-forward PPO cannot solve."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

import games
from marl.collector import VectorCollector
from marl.core import Learner, RecurrentDiscretePolicy, RecurrentPolicy
from marl.errors import CheckpointError, ConfigError, MarlError
from marl.learners.ppo import PPO, PPOConfig
from marl.learners.recurrent_ppo import STATE_IN, STATE_OUT, RecurrentPPO, RecurrentPPOConfig
from marl.learners.registry import build_learner
from memory_tasks import AGENT, CueRecall, greedy_cue_return, train_on_cues

torch.set_num_threads(1)

MASKED = "gym/CartPole-v1?mask_velocity=true"


def small(**overrides) -> RecurrentPPOConfig:
    return RecurrentPPOConfig(**{"hidden_sizes": (8,), "recurrent_size": 6, "rollout_steps": 64, "sequence_length": 5,
                                 "minibatch_size": 4, "num_epochs": 2, **overrides})


def masked_spaces():
    env = games.make(MASKED)
    return env.observation_space(AGENT), env.action_space(AGENT)


def collect(learner, collector, calls: int, steps: int = 10):
    data = []
    for _ in range(calls):
        batch = collector.collect({AGENT: learner.policy(True)}, steps)[AGENT]
        learner.observe(batch)
        data.append(batch)
    return data


# --- stored states and sequences ---------------------------------------------------------------


def test_stored_states_are_the_acting_networks_states_along_each_episode() -> None:
    learner = RecurrentPPO(small(rollout_steps=10_000), *masked_spaces(), seed=0)
    collect(learner, VectorCollector(lambda: games.make(MASKED), 3, seed=1), 6)
    data = learner._stored()
    policy = learner.policy(True)
    episodes = data.info["episode_id"]
    checked = 0
    for episode in np.unique(episodes):
        rows = np.flatnonzero(episodes == episode)
        state = None
        for i in rows:  # one episode's steps in time order, from zeros: the states acting had
            expected_in = np.zeros(learner.network.state_size, np.float32) if state is None else state
            np.testing.assert_allclose(data.info[STATE_IN][i], expected_in, atol=1e-6)
            _, after = policy.step(data.obs[i : i + 1], [state])
            state = after[0]
            np.testing.assert_allclose(data.info[STATE_OUT][i], state, atol=1e-6)
            checked += 1
    assert checked == len(data) and np.abs(data.info[STATE_IN]).sum() > 0


def test_sequences_follow_each_stream_and_break_at_episode_ends_and_every_l_steps(batch) -> None:
    learner = RecurrentPPO(small(sequence_length=3), spaces.Box(-1, 1, (1,), np.float32), spaces.Discrete(2), seed=0)
    # Two interleaved streams (env 0, env 1): env 0 runs episode 7 for 5 steps then episode 8 begins without a
    # flag (a cut); env 1 terminates after its second step and starts episode 9.
    env = [0, 1, 0, 1, 0, 1, 0, 0, 0]
    episode = [7, 5, 7, 5, 7, 9, 7, 7, 8]
    terminated = [False, False, False, True, False, False, False, False, False]
    data = batch(np.zeros((9, 1)), [0] * 9, [0.0] * 9, np.zeros((9, 1)), terminated=terminated, env=env, episode=episode)
    table = learner.sequences(data)
    as_lists = sorted([int(i) for i in row if i >= 0] for row in table)
    assert as_lists == [[0, 2, 4], [1, 3], [5], [6, 7], [8]]
    assert table.shape == (5, 3)


def test_the_updates_unroll_from_stored_states_gives_the_estimates_of_collection() -> None:
    learner = RecurrentPPO(small(rollout_steps=10_000, sequence_length=4), *masked_spaces(), seed=3)
    collect(learner, VectorCollector(lambda: games.make(MASKED), 2, seed=2), 4)
    data = learner._stored()
    estimates = learner.estimate(data, 0.95)
    units, evaluate, rows_of = learner.minibatch_units(data)
    everything = torch.arange(units)
    with torch.no_grad():
        log_probs, entropy, values = evaluate(everything)
    rows = rows_of(everything).numpy()
    assert sorted(rows.tolist()) == list(range(len(data)))  # every row in exactly one sequence
    np.testing.assert_allclose(log_probs.numpy(), estimates.log_probs[rows], atol=1e-5)
    np.testing.assert_allclose(values.numpy(), estimates.raw_values[rows], atol=1e-5)
    assert np.all(entropy.numpy() > 0)


def test_carried_memory_is_kept_per_stream_and_dropped_when_an_episode_ends(batch) -> None:
    learner = RecurrentPPO(small(rollout_steps=10_000), spaces.Box(-1, 1, (1,), np.float32), spaces.Discrete(2), seed=0)
    learner.policy(True)
    learner.observe(batch([[0.5], [-0.5]], [0, 1], [0.0, 0.0], [[0.1], [0.2]], terminated=[False, True],
                          env=[0, 1], episode=[0, 1]))
    learner.observe(batch([[0.1], [0.3]], [0, 1], [0.0, 0.0], [[0.0], [0.0]], env=[0, 1], episode=[0, 2]))
    data = learner._stored()
    np.testing.assert_array_equal(data.info[STATE_IN][2], data.info[STATE_OUT][0])  # env 0 carried on
    np.testing.assert_array_equal(data.info[STATE_IN][3], np.zeros(learner.network.state_size))  # env 1: new episode


# --- the learner ---------------------------------------------------------------------------------


def test_policy_needs_the_collectors_memory_and_checks_state_shapes() -> None:
    learner = RecurrentPPO(small(), *masked_spaces(), seed=0)
    policy = learner.policy(False)
    assert isinstance(policy, RecurrentPolicy) and isinstance(policy, RecurrentDiscretePolicy)
    assert isinstance(learner, Learner)
    assert not hasattr(policy, "action_probabilities")  # probabilities depend on the history, not on obs alone
    with pytest.raises(MarlError, match="memory"):
        policy.act(np.zeros((1, 2), np.float32), rng=np.random.default_rng(0))
    with pytest.raises(MarlError, match="shape"):
        policy.act_recurrent(np.zeros((1, 2), np.float32), None, [np.zeros(3)], rng=np.random.default_rng(0))
    actions, states = policy.act_recurrent(np.zeros((2, 2), np.float32), None, [None, None], rng=np.random.default_rng(0))
    assert actions.shape == (2,) and len(states) == 2 and states[0].shape == (learner.network.state_size,)


@pytest.mark.parametrize("core, shared, size", [("lstm", False, 24), ("lstm", True, 12), ("gru", False, 12), ("gru", True, 6)])
def test_state_size_counts_each_paths_core_state(core, shared, size) -> None:
    learner = RecurrentPPO(small(core=core, shared_network=shared), *masked_spaces(), seed=0)
    assert learner.network.state_size == size
    collect(learner, VectorCollector(lambda: games.make(MASKED), 2, seed=0), 4, steps=8)
    metrics = learner.update()
    assert metrics["charts/minibatch_steps"] > 0 and np.isfinite(metrics["losses/policy"])


def test_box_actions_on_pendulum_learn_from_sequences_with_a_gaussian() -> None:
    env = games.make("gym/Pendulum-v1")
    learner = RecurrentPPO(small(core="gru"), env.observation_space(AGENT), env.action_space(AGENT), seed=0)
    collect(learner, VectorCollector(lambda: games.make("gym/Pendulum-v1"), 2, seed=0), 4, steps=8)
    metrics = learner.update()
    assert np.isfinite(metrics["losses/value"]) and "charts/action_std" in metrics


def test_state_dict_restores_weights_rollout_and_carried_memory() -> None:
    first = RecurrentPPO(small(rollout_steps=10_000), *masked_spaces(), seed=0)
    collect(first, VectorCollector(lambda: games.make(MASKED), 2, seed=0), 3)
    second = RecurrentPPO(small(rollout_steps=10_000), *masked_spaces(), seed=5)
    second.load_state_dict(first.state_dict())
    for a, b in zip(first.network.parameters(), second.network.parameters()):
        assert torch.equal(a, b)
    assert first._carry.keys() == second._carry.keys()
    for stream in first._carry:
        np.testing.assert_array_equal(first._carry[stream][1], second._carry[stream][1])
    np.testing.assert_array_equal(first._stored().info[STATE_IN], second._stored().info[STATE_IN])
    with pytest.raises(CheckpointError, match="recurrent_ppo"):
        RecurrentPPO(small(recurrent_size=4), *masked_spaces(), seed=0).load_state_dict(first.state_dict())
    with pytest.raises(CheckpointError, match="ppo"):
        RecurrentPPO(small(), *masked_spaces(), seed=0).load_state_dict(PPO(PPOConfig(), *masked_spaces(), 0).state_dict())


def test_config_errors_name_the_field_and_the_registry_builds_it() -> None:
    with pytest.raises(ConfigError, match="recurrent_ppo.core"):
        RecurrentPPOConfig(core="rnn")
    with pytest.raises(ConfigError, match="recurrent_ppo.sequence_length"):
        RecurrentPPOConfig(sequence_length=0)
    learner = build_learner("recurrent_ppo", {"recurrent_size": 4, "core": "gru"}, *masked_spaces(), seed=0)
    assert isinstance(learner, RecurrentPPO) and learner.network.state_size == 8


# --- learning: a memory task ---------------------------------------------------------------------


def test_recurrent_ppo_remembers_the_cue_where_feed_forward_ppo_stays_at_chance() -> None:
    shared = dict(rollout_steps=64, num_epochs=4, learning_rate=3e-3, gamma=0.9, entropy_coef=0.0)
    recurrent = RecurrentPPO(RecurrentPPOConfig(hidden_sizes=(16,), recurrent_size=16, sequence_length=2,
                                                minibatch_size=8, **shared),
                             CueRecall().observation_space(AGENT), spaces.Discrete(2), seed=0)
    train_on_cues(recurrent, 150, copies=8, steps=4)
    feed_forward = PPO(PPOConfig(hidden_sizes=(32,), minibatch_size=16, **shared),
                       CueRecall().observation_space(AGENT), spaces.Discrete(2), seed=0)
    train_on_cues(feed_forward, 150, copies=8, steps=4)
    assert greedy_cue_return(recurrent) >= 0.95
    assert greedy_cue_return(feed_forward) <= 0.65


def test_a_batch_that_does_not_fit_the_spaces_is_refused_before_the_network_sees_it(batch) -> None:
    learner = RecurrentPPO(small(), *masked_spaces(), seed=0)
    wrong = batch(np.zeros((2, 3)), [0, 1], [0.0, 0.0], np.zeros((2, 3)))  # masked CartPole observes 2 numbers
    with pytest.raises(ConfigError, match="observation space"):
        learner.observe(wrong)
    with pytest.raises(ConfigError, match="actions must lie"):
        learner.observe(batch(np.zeros((2, 2)), [0, 5], [0.0, 0.0], np.zeros((2, 2))))
    assert learner._carry == {} and learner._stored_rows == 0
