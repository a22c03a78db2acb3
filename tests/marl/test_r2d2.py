"""marl.learners.r2d2 and marl.sequence_replay: value rescaling, sequences, stored state and burn-in, targets,
priorities, masks, checkpoints, config errors, and a memory task a feed-forward DQN cannot solve."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from gymnasium import spaces

import games
from marl.checkpoint import load_checkpoint, save_checkpoint
from marl.collector import VectorCollector
from marl.core import Learner, RecurrentPolicy, Transitions
from marl.errors import CheckpointError, ConfigError, MarlError
from marl.independent import IndependentLearners
from marl.learners.dqn import DQN, DQNConfig
from marl.learners.r2d2 import R2D2, R2D2Config, inverse_value_rescale, n_step_targets, value_rescale
from marl.sequence_replay import MASK, START, STATE, STREAM, sequence_priorities, sequence_slots
from memory_tasks import CueRecall, greedy_cue_return, train_on_cues

torch.set_num_threads(1)

AGENT = "agent_0"
BOX1 = spaces.Box(-1e4, 1e4, shape=(1,), dtype=np.float32)
MASKED_CARTPOLE = "gym/CartPole-v1?mask_velocity=true"


def small(**overrides) -> R2D2Config:
    """A small R2D2 that trains from the first step."""
    base = dict(hidden_sizes=(8,), recurrent_size=8, sequence_length=4, burn_in=0, n_step=2, batch_size=4,
                learning_starts=0, train_frequency=1, learning_rate=1e-3, gamma=0.9)
    base.update(overrides)
    return R2D2Config(**base)


def steps(obs, next_obs, env, episode, terminated=None, truncated=None, actions=None, rewards=None) -> Transitions:
    """One-feature transitions written out by hand (actions 0, rewards 1 unless given)."""
    n = len(obs)
    return Transitions(
        obs=np.asarray(obs, np.float32).reshape(n, 1), actions=np.asarray(actions if actions is not None else [0] * n),
        rewards=np.asarray(rewards if rewards is not None else [1.0] * n, np.float32),
        next_obs=np.asarray(next_obs, np.float32).reshape(n, 1),
        terminated=np.zeros(n, bool) if terminated is None else np.asarray(terminated, bool),
        truncated=np.zeros(n, bool) if truncated is None else np.asarray(truncated, bool),
        info={"env_index": np.asarray(env, np.int64), "episode_id": np.asarray(episode, np.int64)},
    )


def stored(learner: R2D2) -> Transitions:
    """Every sequence in the learner's replay, in insertion order."""
    return learner.buffer.get(np.arange(len(learner.buffer)))


# --- value rescaling ---------------------------------------------------------------------------


def test_value_rescaling_matches_its_formula_and_its_inverse_undoes_it() -> None:
    eps = 1e-3
    x = torch.tensor([-1000.0, -3.0, -1.0, 0.0, 0.5, 3.0, 8.0, 1e5], dtype=torch.float64)
    h = value_rescale(x, eps)
    assert h[5].item() == pytest.approx(1.0 + 0.003, abs=1e-12)  # sqrt(4) − 1 + 3ε
    assert h[6].item() == pytest.approx(2.0 + 0.008, abs=1e-12)  # sqrt(9) − 1 + 8ε
    assert h[2].item() == pytest.approx(-(math.sqrt(2.0) - 1.0) - 0.001, abs=1e-12)
    assert h[3].item() == 0.0
    expected = torch.sign(x) * (torch.sqrt(x.abs() + 1) - 1) + eps * x
    assert torch.allclose(h, expected, rtol=0, atol=1e-12)
    assert torch.allclose(inverse_value_rescale(h, eps), x, rtol=1e-10, atol=1e-9)
    y = torch.linspace(-50.0, 50.0, 101, dtype=torch.float64)
    assert torch.allclose(value_rescale(inverse_value_rescale(y, eps), eps), y, rtol=0, atol=1e-9)


# --- configuration -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [("learning_rate", 0.0), ("gamma", 1.5), ("batch_size", 0), ("loss", "l1"), ("core", "rnn"), ("recurrent_size", 0),
     ("hidden_sizes", (0,)), ("n_step", 0), ("burn_in", -1), ("priority_eta", 1.5), ("prioritized_alpha", -0.1),
     ("rescaling_epsilon", 0.0), ("sequence_length", 5), ("sequence_length", 0), ("tau", 0.0)],
)
def test_bad_config_raises_config_error_naming_the_field(field, value) -> None:
    with pytest.raises(ConfigError, match=rf"^r2d2\.{field}(\[0\])?: "):
        R2D2Config(**{field: value})


def test_burn_in_longer_than_half_a_sequence_and_bad_spaces_or_seeds_are_rejected() -> None:
    with pytest.raises(ConfigError, match=r"^r2d2\.burn_in: at most sequence_length / 2 = 4"):
        R2D2Config(sequence_length=8, burn_in=5)
    with pytest.raises(ConfigError, match="Discrete"):
        R2D2(small(), BOX1, spaces.Box(-1.0, 1.0, shape=(1,)), seed=0)
    with pytest.raises(ConfigError, match="seed"):
        R2D2(small(), BOX1, spaces.Discrete(2), seed=-1)
    with pytest.raises(ConfigError, match="R2D2Config"):
        R2D2(DQNConfig(), BOX1, spaces.Discrete(2), seed=0)
    learner = R2D2(small(), BOX1, spaces.Discrete(2), seed=0)
    with pytest.raises(ConfigError, match=r"actions must lie in \[0, 2\)"):
        learner.observe(steps([0.0], [1.0], [0], [0], actions=[2]))


# --- sequences -----------------------------------------------------------------------------------


def test_sequences_overlap_by_half_never_mix_episodes_and_pad_with_a_mask() -> None:
    """L = 4: episode 7 (7 steps, terminated) and, on another copy, episode 8 (3 steps, cut) then 9 (2 steps, truncated)."""
    learner = R2D2(small(), BOX1, spaces.Discrete(2), seed=0)
    # Observation of step t of episode e: 100e + t; the final next_obs of an episode is 100e + 50.
    ep7 = [(700 + t, 700 + t + 1 if t < 6 else 750) for t in range(7)]
    ep8 = [(800 + t, 801 + t if t < 2 else 850) for t in range(3)]
    ep9 = [(900 + t, 901 + t if t < 1 else 950) for t in range(2)]
    rows = []  # interleave the two copies, each in time order
    other = [(o, n, 8) for o, n in ep8] + [(o, n, 9) for o, n in ep9]
    for t in range(7):
        rows.append((*ep7[t], 0, 7, t == 6, False))
        if t < len(other):
            o, n, e = other[t]
            rows.append((o, n, 1, e, False, e == 9 and o == 901))
    obs, nxt, env, episode, term, trunc = map(list, zip(*rows))
    # Two observe calls, so sequences also span calls.
    for part in (slice(0, 5), slice(5, None)):
        learner.observe(steps(obs[part], nxt[part], env[part], episode[part], term[part], trunc[part]))
    batch = stored(learner)
    got = sorted(
        (int(e), int(s), [int(v) for v in o[:, 0]], int(nx[0]), [int(m) for m in mask])
        for e, s, o, nx, mask in zip(batch.info["episode_id"], batch.info[START], batch.obs, batch.next_obs, batch.info[MASK])
    )
    assert got == [
        (7, 0, [700, 701, 702, 703], 704, [1, 1, 1, 1]),
        (7, 2, [702, 703, 704, 705], 706, [1, 1, 1, 1]),
        (7, 4, [704, 705, 706, 750], 0, [1, 1, 1, 0]),  # slot 3: the terminal next_obs, then nothing
        (8, 0, [800, 801, 802, 850], 0, [1, 1, 1, 0]),  # cut by episode 9: bootstraps from slot 3
        (9, 0, [900, 901, 950, 0], 0, [1, 1, 0, 0]),
    ]
    by_key = {(int(e), int(s)): i for i, (e, s) in enumerate(zip(batch.info["episode_id"], batch.info[START]))}
    assert list(batch.terminated[by_key[(7, 4)]]) == [False, False, True, False]
    assert list(batch.truncated[by_key[(9, 0)]]) == [False, True, False, False]
    assert not batch.terminated[by_key[(8, 0)]].any() and not batch.truncated[by_key[(8, 0)]].any()
    # marl.buffers.stream_ids: env copy e, agent 0 is stream e · 2^20.
    assert list(batch.info[STREAM][[by_key[(7, 0)], by_key[(8, 0)]]]) == [0, 1 << 20]
    assert (batch.legal_mask[by_key[(9, 0)]].sum(axis=1) == [2, 2, 2, 0]).all()  # the bootstrap slot keeps its mask
    # Stored states: zeros at an episode's start; at step 2 the acting network's state after steps 0 and 1.
    for key in ((7, 0), (8, 0), (9, 0)):
        assert not batch.info[STATE][by_key[key]].any()
    net = learner.policy().net
    _, after_two = net.unroll(torch.tensor([[[700.0], [701.0]]]), torch.zeros(1, net.state_size))
    assert np.allclose(batch.info[STATE][by_key[(7, 2)]], after_two[0].numpy(), atol=1e-6)


def test_a_sequence_that_would_train_nothing_is_not_stored() -> None:
    learner = R2D2(small(sequence_length=4, burn_in=2), BOX1, spaces.Discrete(2), seed=0)
    learner.observe(steps([0.0, 1.0], [1.0, 2.0], [0, 0], [0, 0], terminated=[False, True]))  # 2 steps, all burn-in
    assert len(learner.buffer) == 0
    learner = R2D2(small(sequence_length=4, burn_in=2, burn_in_at_episode_start=False), BOX1, spaces.Discrete(2), seed=0)
    learner.observe(steps([0.0, 1.0], [1.0, 2.0], [0, 0], [0, 0], terminated=[False, True]))
    assert len(learner.buffer) == 1


def test_padding_and_burn_in_rewards_are_masked_out_of_the_loss() -> None:
    learner = R2D2(small(sequence_length=6, burn_in=2, n_step=2), BOX1, spaces.Discrete(2), seed=0)
    learner.observe(steps([0.1 * t for t in range(5)], [0.1 * (t + 1) for t in range(5)], [0] * 5, [3] * 5,
                          truncated=[False] * 4 + [True], actions=[0, 1, 0, 1, 1], rewards=[1.0, 2.0, 3.0, 4.0, 5.0]))
    batch = stored(learner)
    assert len(batch) == 1 and list(batch.info[MASK][0]) == [1, 1, 1, 1, 1, 0]
    loss, abs_td, trained, _ = learner.sequence_loss(batch)
    assert list(trained[0]) == [False, False, True, True, True, False]
    assert (abs_td[0, ~trained[0]] == 0).all() and (abs_td[0, trained[0]] > 0).all()
    changed = learner.buffer.get(np.arange(1))
    changed.rewards[0, 5] = 1e6  # padding: slot 5 is the bootstrap observation, step 5 and slot 6 are padding
    changed.actions[0, 5] = 1
    changed.terminated[0, 5] = True
    changed.next_obs[0] = 1e3
    changed.next_legal_mask[0] = 0
    changed.rewards[0, :2] = -1e6  # burn-in: no trained step's n-step return reaches back to them
    loss2, abs_td2, _, _ = learner.sequence_loss(changed)
    assert loss2.item() == loss.item() and np.array_equal(abs_td2, abs_td)
    changed.obs[0, 5] = 7.0  # the bootstrap slot of the truncated last step is used
    assert learner.sequence_loss(changed)[0].item() != loss.item()


def test_n_step_double_q_targets_match_a_hand_computation() -> None:
    """n = 2, γ = 0.5, two actions; row 0 runs on, row 1 terminates at step 1, row 2 is truncated at step 1."""
    gamma = 0.5
    rewards = torch.tensor([[1.0, 2.0, 4.0], [1.0, 3.0, 99.0], [1.0, 3.0, 99.0]])
    terminated = torch.tensor([[False, False, False], [False, True, False], [False, False, False]])
    mask = torch.tensor([[True, True, True], [True, True, False], [True, True, False]])
    q_select = torch.zeros(3, 4, 2)
    q_eval = torch.zeros(3, 4, 2)
    legal = torch.ones(3, 4, 2, dtype=torch.bool)
    q_select[0, 2] = torch.tensor([9.0, 1.0])
    legal[0, 2] = torch.tensor([False, True])  # a* = 1 despite Q prefers 0
    q_eval[0, 2] = torch.tensor([100.0, 6.0])
    q_select[0, 3] = torch.tensor([5.0, 1.0])  # a* = 0: the online network selects ...
    q_eval[0, 3] = torch.tensor([10.0, 20.0])  # ... the target network evaluates (10, not the max 20)
    q_select[2, 2] = torch.tensor([0.0, 1.0])
    q_eval[2, 2] = torch.tensor([3.0, 8.0])
    y = n_step_targets(rewards, terminated, mask, q_select, q_eval, legal, gamma, 2, None)
    assert torch.allclose(y[0], torch.tensor([1 + 0.5 * 2 + 0.25 * 6, 2 + 0.5 * 4 + 0.25 * 10, 4 + 0.5 * 10]))
    assert torch.allclose(y[1, :2], torch.tensor([1 + 0.5 * 3, 3.0]))  # termination: nothing bootstrapped
    assert torch.allclose(y[2, :2], torch.tensor([1 + 0.5 * 3 + 0.25 * 8, 3 + 0.5 * 8]))  # truncation bootstraps slot 2
    rescaled = n_step_targets(rewards, terminated, mask, q_select, q_eval, legal, gamma, 2, 1e-3)
    inner = 1 + 0.5 * 2 + 0.25 * inverse_value_rescale(torch.tensor(6.0), 1e-3)
    assert rescaled[0, 0].item() == pytest.approx(value_rescale(inner, 1e-3).item(), rel=1e-6)
    legal[2, 2] = False  # no legal action at the bootstrap slot: nothing continues
    assert n_step_targets(rewards, terminated, mask, q_select, q_eval, legal, gamma, 2, None)[2, 1].item() == 3.0


# --- priorities ----------------------------------------------------------------------------------


def test_sequence_priority_mixes_max_and_mean_of_the_trained_steps() -> None:
    abs_td = np.array([[1.0, 2.0, 3.0, 100.0], [4.0, 50.0, 0.0, 0.0], [7.0, 7.0, 7.0, 7.0]])
    mask = np.array([[1, 1, 1, 0], [1, 0, 0, 0], [0, 0, 0, 0]], dtype=bool)
    assert np.allclose(sequence_priorities(abs_td, mask, 0.9), [0.9 * 3 + 0.1 * 2, 4.0, 0.0])
    assert np.allclose(sequence_priorities(abs_td, mask, 0.0), [2.0, 4.0, 0.0])


def test_a_gradient_step_writes_the_mixed_priorities_back_to_the_sum_tree() -> None:
    config = small(sequence_length=4, batch_size=3, learning_starts=10**6)
    learner = R2D2(config, BOX1, spaces.Discrete(2), seed=1)
    learner.observe(steps([0.1 * t for t in range(9)], [0.1 * (t + 1) for t in range(9)], [0] * 9, [0] * 9,
                          terminated=[False] * 8 + [True], rewards=list(range(9))))
    rng_state = dict(learner._rng.bit_generator.state)
    probe = np.random.default_rng()
    probe.bit_generator.state = rng_state
    batch = learner.buffer.sample(config.batch_size, probe, beta=config.prioritized_beta)
    _, abs_td, trained, _ = learner.sequence_loss(batch)
    expected = (sequence_priorities(abs_td, trained, 0.9) + config.prioritized_epsilon) ** config.prioritized_alpha
    learner._gradient_step()
    assert np.allclose(learner.buffer._tree.get(batch.info["indices"]), expected, rtol=1e-6)


# --- stored state and burn-in ----------------------------------------------------------------------


class Recording:
    """A recurrent policy that records, per call, each row's state before and after its step."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.calls: list[tuple[list, list]] = []

    def act_recurrent(self, obs, legal_mask, states, *, rng):
        actions, out = self.inner.act_recurrent(obs, legal_mask, states, rng=rng)
        self.calls.append(([None if s is None else np.array(s) for s in states], [np.array(s) for s in out]))
        return actions, out

    def act(self, obs, legal_mask=None, *, rng):
        raise MarlError("recurrent only")


@pytest.mark.parametrize("core", ["lstm", "gru"])
def test_a_sequence_replayed_from_its_stored_state_gives_the_acting_state_after_burn_in(core) -> None:
    config = small(core=core, sequence_length=8, burn_in=4, learning_starts=10**6)
    env = games.make(MASKED_CARTPOLE)
    learner = R2D2(config, env.observation_space(AGENT), env.action_space(AGENT), seed=3)
    collector = VectorCollector(lambda: games.make(MASKED_CARTPOLE), 2, seed=3)
    acted = {}  # (episode id, step) -> (state before, state after) of the acting policy
    counts: dict[int, int] = {}  # steps of each episode seen so far
    for _ in range(4):
        policy = Recording(learner.policy(explore=True))
        assert isinstance(policy, RecurrentPolicy)
        batch = collector.collect({AGENT: policy}, 40)[AGENT]
        learner.observe(batch)
        assert all(len(before) == 2 for before, _ in policy.calls)  # one row per copy per call, in copy order
        for k in range(2):
            # A one-agent parallel game finishes every move at once: copy k's j-th transition is its j-th row.
            mine = np.flatnonzero(batch.info["env_index"] == k)
            assert len(mine) == len(policy.calls)
            for (before, after), i in zip(policy.calls, mine):
                episode = int(batch.info["episode_id"][i])
                t = counts.get(episode, 0)
                counts[episode] = t + 1
                acted[(episode, t)] = (before[k], after[k])
    replay = stored(learner)
    assert len(replay) >= 6
    slots, _ = sequence_slots(replay)
    burn = torch.from_numpy(learner.burn_in_rows(replay))
    assert bool(burn.all())
    with torch.no_grad():
        _, after_burn_in = learner.unroll_online(torch.from_numpy(slots), torch.from_numpy(replay.info[STATE]), burn)
    for i in range(len(replay)):
        episode, start = int(replay.info["episode_id"][i]), int(replay.info[START][i])
        before, _ = acted[(episode, start)]
        expected_start = np.zeros(learner.online.state_size, np.float32) if before is None else before
        assert np.allclose(replay.info[STATE][i], expected_start, atol=1e-6, rtol=0)
        assert replay.info[MASK][i].sum() > config.burn_in
        _, acting_after = acted[(episode, start + config.burn_in - 1)]
        assert np.abs(after_burn_in[i].numpy() - acting_after).max() <= 1e-6
    assert (replay.info[START] > 0).any()  # some sequences start mid-episode, from a non-zero stored state
    assert np.abs(replay.info[STATE][replay.info[START] > 0]).max() > 1e-3


# --- acting --------------------------------------------------------------------------------------


def test_acting_keeps_to_the_legal_actions_and_needs_its_memory() -> None:
    learner = R2D2(small(epsilon_start=0.5, epsilon_decay_steps=0, epsilon_end=0.5), BOX1, spaces.Discrete(4), seed=0)
    rng = np.random.default_rng(0)
    mask = np.array([[0, 1, 0, 1], [1, 0, 0, 0], [0, 0, 1, 1]], dtype=np.int8)
    for explore in (True, False):
        policy = learner.policy(explore)
        states = [None, None, None]
        for _ in range(50):
            actions, states = policy.act_recurrent(np.ones((3, 1), np.float32), mask, states, rng=rng)
            assert all(mask[i, a] for i, a in enumerate(actions))
    with pytest.raises(MarlError, match="act_recurrent"):
        learner.policy().act(np.ones((1, 1), np.float32), rng=rng)


def test_independent_r2d2_learners_train_on_a_turn_based_game_with_action_masks() -> None:
    game = "openspiel/kuhn_poker"
    env = games.make(game)
    agents = list(env.possible_agents)
    learners = {a: R2D2(small(sequence_length=2, n_step=1), env.observation_space(a), env.action_space(a), seed=i)
                for i, a in enumerate(agents)}
    joint = IndependentLearners(learners)
    collector = VectorCollector(lambda: games.make(game), 3, seed=0)
    metrics: dict[str, float] = {}
    for _ in range(30):
        joint.observe(collector.collect(joint.policies(explore=True), 4))
        metrics.update(joint.update())
    assert all(np.isfinite(metrics[f"{a}/losses/td"]) for a in agents)
    for learner in learners.values():
        replay = stored(learner)
        assert len(replay) > 10
        real = replay.info[MASK].astype(bool)
        assert (replay.legal_mask[real].sum(axis=-1) >= 1).all()  # the game's masks reach the replay


# --- state -----------------------------------------------------------------------------------------


def test_state_dict_round_trip_through_a_checkpoint_gives_identical_subsequent_updates(tmp_path) -> None:
    config = small(sequence_length=6, burn_in=2, learning_starts=20, batch_size=4, train_frequency=2)
    env = games.make(MASKED_CARTPOLE)
    spaces_ = (env.observation_space(AGENT), env.action_space(AGENT))
    first = R2D2(config, *spaces_, seed=5)
    collector = VectorCollector(lambda: games.make(MASKED_CARTPOLE), 2, seed=5)
    for _ in range(20):
        first.observe(collector.collect({AGENT: first.policy()}, 5)[AGENT])
        first.update()
    assert first.num_gradient_steps > 0 and first.writer.state_dict()["streams"]
    save_checkpoint(tmp_path / "r2d2.ckpt", first.state_dict(), {})
    second = R2D2(config, *spaces_, seed=99)
    second.load_state_dict(load_checkpoint(tmp_path / "r2d2.ckpt")[0])
    for _ in range(5):
        policy = first.policy()
        second.policy()
        batch = collector.collect({AGENT: policy}, 5)[AGENT]
        first.observe(batch)
        second.observe(batch)
        assert first.update() == second.update()
    for a, b in zip(first.online.parameters(), second.online.parameters()):
        assert torch.equal(a, b)
    assert np.array_equal(stored(first).info[STATE], stored(second).info[STATE])
    assert isinstance(second, Learner)
    with pytest.raises(CheckpointError, match="recurrent_size"):
        R2D2(small(sequence_length=6, burn_in=2, recurrent_size=4), *spaces_, seed=0).load_state_dict(first.state_dict())
    with pytest.raises(CheckpointError, match="dqn"):
        R2D2(config, *spaces_, seed=0).load_state_dict(DQN(DQNConfig(), *spaces_, seed=0).state_dict())


# --- learning: a memory task -------------------------------------------------------------------------


def test_r2d2_remembers_the_cue_where_a_feed_forward_dqn_stays_at_chance() -> None:
    schedule = dict(learning_starts=200, train_frequency=4, batch_size=32, learning_rate=3e-3, target_update_interval=25,
                    epsilon_decay_steps=2000, epsilon_end=0.05, gamma=0.9)
    r2d2 = R2D2(R2D2Config(hidden_sizes=(16,), recurrent_size=16, sequence_length=2, burn_in=0, n_step=1, **schedule),
                CueRecall().observation_space(AGENT), spaces.Discrete(2), seed=0)
    train_on_cues(r2d2, 1000)
    dqn = DQN(DQNConfig(hidden_sizes=(32,), **schedule), CueRecall().observation_space(AGENT), spaces.Discrete(2), seed=0)
    train_on_cues(dqn, 1000)
    assert greedy_cue_return(r2d2) >= 0.95
    assert greedy_cue_return(dqn) <= 0.65
