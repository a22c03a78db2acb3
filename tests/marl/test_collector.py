"""marl.collector.VectorCollector: lockstep batching, AEC reward credit, truncation flags, seeding."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

import games
from games.openspiel_env import OpenSpielParallelEnv, load_game
from marl.collector import VectorCollector
from marl.core import Transitions
from marl.play import UniformRandomPolicy
from marl.errors import ConfigError, MarlError

torch.set_num_threads(1)

PASS, BET = 0, 1  # Kuhn poker actions: pass/check/fold, bet/call


class CountingPolicy:
    """Uniform over legal actions, recording the batch size of every call."""

    def __init__(self, num_actions: int) -> None:
        self.inner = UniformRandomPolicy(spaces.Discrete(num_actions))
        self.batches: list[int] = []

    def act(self, obs, legal_mask=None, *, rng):
        self.batches.append(len(obs))
        return self.inner.act(obs, legal_mask, rng=rng)


class FixedPolicy:
    """Always the same action."""

    def __init__(self, action: int) -> None:
        self.action = action

    def act(self, obs, legal_mask=None, *, rng):
        if legal_mask is not None:
            assert legal_mask[:, self.action].all(), "the scripted action must be legal"
        return np.full(len(obs), self.action, dtype=np.int64)


def _rows_of(t: Transitions, env: int, episode: int | None = None) -> np.ndarray:
    keep = t.info["env_index"] == env
    if episode is not None:
        keep &= t.info["episode_id"] == episode
    rows = np.flatnonzero(keep)
    return rows[np.lexsort((t.info["episode_step"][rows], t.info["episode_id"][rows]))]


def test_rps_repeated_rounds_in_lockstep_with_one_call_per_shared_policy() -> None:
    rounds, num_envs, steps = 3, 4, 12
    collector = VectorCollector(lambda: games.make("matrix/rps", rounds=rounds), num_envs, seed=0)
    shared = CountingPolicy(3)
    out = collector.collect(shared, steps)
    # One call per step for the one shared policy, covering both agents of all four copies.
    assert shared.batches == [2 * num_envs] * steps
    payoffs = games.model("matrix/rps").payoffs
    a, b = out["player_0"], out["player_1"]
    assert len(a) == len(b) == num_envs * steps
    for t in (a, b):
        assert t.obs.shape == (num_envs * steps, 6) and t.actions.dtype.kind == "i"
        assert t.legal_mask is None and not t.truncated.any()
        # Rounds 0, 1, 2 per episode, terminated exactly on the last round.
        np.testing.assert_array_equal(t.terminated, t.info["episode_step"] == rounds - 1)
    # Transitions of both players line up row by row (same env, episode, round), so rewards can be checked.
    for key in ("env_index", "episode_id", "episode_step"):
        np.testing.assert_array_equal(a.info[key], b.info[key])
    np.testing.assert_array_equal(a.rewards, payoffs[0][a.actions, b.actions])
    np.testing.assert_array_equal(b.rewards, payoffs[1][a.actions, b.actions])
    # The observation of a round is the one-hot previous joint action; next_obs links rounds.
    expected_next = np.zeros((len(a), 6), dtype=np.float32)
    expected_next[np.arange(len(a)), a.actions] = 1.0
    expected_next[np.arange(len(a)), 3 + b.actions] = 1.0
    np.testing.assert_array_equal(a.next_obs, expected_next)
    for env in range(num_envs):
        rows = _rows_of(a, env)
        assert len(rows) == steps and len(set(a.info["episode_id"][rows])) == steps // rounds
        for i, j in zip(rows[:-1], rows[1:]):
            if not a.terminated[i]:
                np.testing.assert_array_equal(a.next_obs[i], a.obs[j])
            else:
                np.testing.assert_array_equal(a.obs[j], np.zeros(6))  # a fresh episode
    stats = collector.episode_stats()
    assert len(stats.lengths) == num_envs * steps // rounds and set(stats.lengths) == {rounds}
    for episode, ret in zip(stats.episode_ids, stats.returns["player_0"]):
        assert ret == pytest.approx(a.rewards[a.info["episode_id"] == episode].sum())
    assert collector.episode_stats().lengths == []  # stats are handed out once
    assert collector.num_env_steps == num_envs * steps


def test_distinct_policy_objects_get_one_call_each_per_step() -> None:
    collector = VectorCollector(lambda: games.make("matrix/rps", rounds=2), 3, seed=0)
    p0, p1 = CountingPolicy(3), CountingPolicy(3)
    collector.collect({"player_0": p0, "player_1": p1}, 5)
    assert p0.batches == p1.batches == [3] * 5


def test_same_seed_same_data_and_different_seed_different_data() -> None:
    def run(seed: int) -> dict[str, Transitions]:
        collector = VectorCollector(lambda: games.make("openspiel/kuhn_poker"), 3, seed=seed)
        env = collector.envs[0]
        return collector.collect({a: UniformRandomPolicy(env.action_space(a)) for a in env.possible_agents}, 40)

    first, second, other = run(5), run(5), run(6)
    for agent in first:
        np.testing.assert_array_equal(first[agent].obs, second[agent].obs)
        np.testing.assert_array_equal(first[agent].actions, second[agent].actions)
        np.testing.assert_array_equal(first[agent].rewards, second[agent].rewards)
    assert not np.array_equal(first["player_0"].actions[:30], other["player_0"].actions[:30])


def test_kuhn_aec_rewards_sum_to_returns_and_reach_the_last_action() -> None:
    collector = VectorCollector(lambda: games.make("openspiel/kuhn_poker"), 4, seed=1)
    env = collector.envs[0]
    policies = {a: UniformRandomPolicy(env.action_space(a)) for a in env.possible_agents}
    parts = [collector.collect(policies, 7) for _ in range(30)]  # pending transitions cross calls
    stats = collector.episode_stats()
    assert len(stats.lengths) > 100
    merged = {agent: [p[agent] for p in parts] for agent in env.possible_agents}
    for agent, chunks in merged.items():
        rewards = np.concatenate([c.rewards for c in chunks])
        episodes = np.concatenate([c.info["episode_id"] for c in chunks])
        terminated = np.concatenate([c.terminated for c in chunks])
        masks = np.concatenate([c.legal_mask for c in chunks])
        next_masks = np.concatenate([c.next_legal_mask for c in chunks])
        assert masks.shape[1] == 2 and (masks.sum(axis=1) >= 1).all()
        # The terminal observation has nothing legal; every other next observation has a move.
        np.testing.assert_array_equal(next_masks.sum(axis=1) == 0, terminated)
        for episode, ret in zip(stats.episode_ids, stats.returns[agent]):
            rows = episodes == episode
            assert rewards[rows].sum() == pytest.approx(ret)
            assert terminated[rows].sum() == 1 and terminated[rows][-1]
        assert not np.concatenate([c.truncated for c in chunks]).any()
    # Kuhn poker is zero-sum: the returns cancel episode by episode.
    np.testing.assert_allclose(np.add(stats.returns["player_0"], stats.returns["player_1"]), 0.0)


def test_kuhn_fold_after_bet_credits_the_waiting_bettor() -> None:
    collector = VectorCollector(lambda: games.make("openspiel/kuhn_poker"), 4, seed=2)
    out = collector.collect_episodes({"player_0": FixedPolicy(BET), "player_1": FixedPolicy(PASS)}, 8)
    bettor, folder = out["player_0"], out["player_1"]
    # player_0 bets and waits; player_1 folds; the +1 reaches player_0's bet transition.
    assert len(bettor) == len(folder) == 8
    np.testing.assert_array_equal(bettor.actions, BET)
    np.testing.assert_array_equal(bettor.rewards, 1.0)
    np.testing.assert_array_equal(folder.rewards, -1.0)
    assert bettor.terminated.all() and folder.terminated.all()
    assert collector.episode_stats().returns["player_0"] == [1.0] * 8


def test_kuhn_check_bet_fold_credits_the_bet_and_links_a_players_two_moves() -> None:
    collector = VectorCollector(lambda: games.make("openspiel/kuhn_poker"), 2, seed=3)
    out = collector.collect_episodes({"player_0": FixedPolicy(PASS), "player_1": FixedPolicy(BET)}, 4)
    first, second = out["player_0"], out["player_1"]
    # player_0: check (nothing yet, the game goes on), then fold (-1). player_1: bet, +1 on its bet.
    assert len(first) == 8 and len(second) == 4
    np.testing.assert_array_equal(second.rewards, 1.0)
    assert second.terminated.all()
    for episode in np.unique(first.info["episode_id"]):
        rows = np.flatnonzero(first.info["episode_id"] == episode)
        check, fold = rows[np.argsort(first.info["episode_step"][rows])]
        assert (first.rewards[check], first.terminated[check]) == (0.0, False)
        assert (first.rewards[fold], first.terminated[fold]) == (-1.0, True)
        # The check runs from player_0's first move to its observation at its second move.
        np.testing.assert_array_equal(first.next_obs[check], first.obs[fold])
        np.testing.assert_array_equal(first.next_legal_mask[check], first.legal_mask[fold])
        assert first.info["episode_step"][fold] - first.info["episode_step"][check] == 2


def test_turn_based_game_as_parallel_env_credits_waiting_agents_too() -> None:
    # OpenSpielParallelEnv serves Kuhn poker with an all-zero mask for the agent not to move.
    collector = VectorCollector(lambda: OpenSpielParallelEnv(load_game("kuhn_poker")), 3, seed=4)
    out = collector.collect_episodes({"player_0": FixedPolicy(BET), "player_1": FixedPolicy(PASS)}, 6)
    np.testing.assert_array_equal(out["player_0"].rewards, 1.0)
    np.testing.assert_array_equal(out["player_1"].rewards, -1.0)
    assert len(out["player_0"]) == len(out["player_1"]) == 6


def test_simple_spread_truncates_at_max_cycles_and_never_terminates() -> None:
    max_cycles, num_envs = 5, 4
    collector = VectorCollector(lambda: games.make("mpe/simple_spread", max_cycles=max_cycles), num_envs, seed=0)
    shared = CountingPolicy(5)
    out = collector.collect(shared, 12)
    assert shared.batches == [3 * num_envs] * 12
    for agent, t in out.items():
        assert len(t) == 12 * num_envs and t.obs.shape == (12 * num_envs, 18)
        assert not t.terminated.any()
        np.testing.assert_array_equal(t.truncated, t.info["episode_step"] == max_cycles - 1)
        # The truncated step's next_obs is the real last observation (learners bootstrap from it).
        last = np.flatnonzero(t.truncated)
        assert len(last) == 2 * num_envs and np.abs(t.next_obs[last]).sum() > 0
    stats = collector.episode_stats()
    assert stats.lengths == [max_cycles] * (2 * num_envs)


def test_collect_episodes_returns_exactly_the_requested_complete_episodes() -> None:
    collector = VectorCollector(lambda: games.make("matrix/prisoners_dilemma", rounds=3), 4, seed=0)
    policy = UniformRandomPolicy(collector.envs[0].action_space("player_0"))
    collector.collect(policy, 2)  # leaves every copy mid-episode: those episodes are abandoned
    collector.episode_stats()
    out = collector.collect_episodes(policy, 7)
    stats = collector.episode_stats()
    assert len(stats.lengths) == 7 and len(set(stats.episode_ids)) == 7
    for t in out.values():
        assert len(t) == 21 and t.terminated.sum() == 7
        assert set(t.info["episode_id"].tolist()) == set(stats.episode_ids)
    # Afterwards every copy starts a fresh episode.
    again = collector.collect(policy, 1)["player_0"]
    np.testing.assert_array_equal(again.info["episode_step"], 0)


def test_single_agent_gym_env_box_actions() -> None:
    collector = VectorCollector(lambda: games.make("gym/Pendulum-v1", max_episode_steps=10), 2, seed=0)
    policy = UniformRandomPolicy(collector.envs[0].action_space("agent_0"))
    t = collector.collect(policy, 15)["agent_0"]
    assert t.actions.shape == (30, 1) and t.actions.dtype == np.float32
    np.testing.assert_array_equal(t.truncated, t.info["episode_step"] == 9)
    assert not t.terminated.any()


def test_empty_results_have_the_right_shapes() -> None:
    collector = VectorCollector(lambda: games.make("openspiel/kuhn_poker"), 1, seed=0)
    out = collector.collect(FixedPolicy(PASS), 0)
    assert out["player_0"].obs.shape == (0, 11) and out["player_0"].legal_mask.shape == (0, 2)


def test_bad_input_is_rejected() -> None:
    with pytest.raises(ConfigError, match="num_envs"):
        VectorCollector(lambda: games.make("matrix/rps"), 0, seed=0)
    with pytest.raises(ConfigError, match="ParallelEnv or AECEnv"):
        VectorCollector(lambda: object(), 1, seed=0)

    class Wrong:
        def act(self, obs, legal_mask=None, *, rng):
            return np.zeros(len(obs) + 1, dtype=np.int64)

    collector = VectorCollector(lambda: games.make("matrix/rps"), 2, seed=0)
    with pytest.raises(MarlError, match="actions for 4 observations"):
        collector.collect(Wrong(), 1)
    with pytest.raises(ConfigError, match="player_1"):
        collector.collect({"player_0": Wrong()}, 1)


class _CountingMemory:
    """A RecurrentPolicy whose state counts the agent's moves in the episode; it plays the count (mod 5)."""

    def __init__(self) -> None:
        self.starts = 0

    def act_recurrent(self, obs, legal_mask, states, *, rng):
        counts = [0 if s is None else s + 1 for s in states]
        self.starts += sum(s is None for s in states)
        return np.asarray([c % 5 for c in counts], dtype=np.int64), counts

    def act(self, obs, legal_mask=None, *, rng):
        raise AssertionError("the collector must call act_recurrent")


def test_recurrent_memory_restarts_per_episode_and_survives_a_new_policy_object() -> None:
    make = lambda: games.make("mpe/simple_spread", max_cycles=4)  # noqa: E731
    collector = VectorCollector(make, 2, 0)
    first = _CountingMemory()
    out = collector.collect(first, 3)
    second = _CountingMemory()  # new weights mid-episode: the carried counts go on
    out2 = collector.collect(second, 5)
    assert first.starts == 2 * 3  # 2 copies x 3 agents begin an episode
    assert second.starts == 2 * 3  # the second episode of each copy begins inside the second call
    for batch in (out, out2):
        for agent, t in batch.items():
            # the action is the move number within the episode: memory restarted at every episode start
            np.testing.assert_array_equal(t.actions, t.info["episode_step"] % 5)


# --- saving and restoring ----------------------------------------------------------------------------


def _same_transitions(a: dict[str, Transitions], b: dict[str, Transitions]) -> None:
    assert list(a) == list(b)
    for agent in a:
        for name in ("obs", "actions", "rewards", "next_obs", "terminated", "truncated", "legal_mask", "next_legal_mask"):
            x, y = getattr(a[agent], name), getattr(b[agent], name)
            assert (x is None) == (y is None), (agent, name)
            if x is not None:
                assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), (agent, name)
        for key in a[agent].info:
            np.testing.assert_array_equal(a[agent].info[key], b[agent].info[key])


@pytest.mark.parametrize("game, options, steps", [
    ("openspiel/kuhn_poker", {}, 7),  # AEC: pending rewards, dead steps, chance cards from the reset seed
    ("matrix/rps", {"rounds": 5}, 7),
    ("mpe/simple_spread", {"max_cycles": 25}, 11),  # parallel, Box observations, three agents
    ("gym/CartPole-v1", {}, 13),  # classic control: physics rebuilt by replay from the reset seed
    ("gym/CliffWalking-v1", {}, 13),  # toy text: 0-d integer observations
    ("switch_riddle", {"n": 3}, 4),
])
def test_a_restored_collector_continues_exactly_where_the_saved_one_stood(tmp_path, game, options, steps) -> None:
    from marl.checkpoint import load_checkpoint, save_checkpoint

    def make():
        return games.make(game, **options)

    one = VectorCollector(make, 3, seed=5)
    policy = {agent: UniformRandomPolicy(one.envs[0].action_space(agent)) for agent in one.possible_agents}
    one.collect(policy, steps)
    one.episode_stats()
    save_checkpoint(tmp_path / "c.pt", {"collector": one.state_dict()})
    state = load_checkpoint(tmp_path / "c.pt")[0]["collector"]
    assert any(not copy["needs_reset"] and copy["log"] for copy in state["copies"])  # mid-episode
    two = VectorCollector(make, 3, seed=5)
    two.load_state_dict(state)
    for _ in range(3):
        _same_transitions(one.collect(policy, steps), two.collect(policy, steps))
        a, b = one.episode_stats(), two.episode_stats()
        assert (a.returns, a.lengths, a.episode_ids) == (b.returns, b.lengths, b.episode_ids)
    assert one.num_env_steps == two.num_env_steps


def test_recurrent_memory_is_saved_with_the_episodes() -> None:
    make = lambda: games.make("mpe/simple_spread", max_cycles=6)  # noqa: E731
    one = VectorCollector(make, 2, seed=1)
    policy = _CountingMemory()
    one.collect(policy, 3)
    two = VectorCollector(make, 2, seed=1)
    two.load_state_dict(one.state_dict())
    # The memory counts moves since the episode began: it continues at 3, not at 0.
    _same_transitions(one.collect(policy, 5), two.collect(policy, 5))
    assert two.state_dict()["copies"][0]["memory"] == one.state_dict()["copies"][0]["memory"]


def test_a_replay_that_ends_elsewhere_or_a_malformed_state_is_refused() -> None:
    from marl.collector import ReplayMismatch
    from marl.errors import CheckpointError

    make = lambda: games.make("openspiel/kuhn_poker")  # noqa: E731
    one = VectorCollector(make, 2, seed=3)
    one.collect(UniformRandomPolicy(spaces.Discrete(2)), 1)
    state = one.state_dict()
    copy = state["copies"][0]
    copy["log"] = [1 - copy["log"][0]] + copy["log"][1:]  # another first move: the replay ends elsewhere
    with pytest.raises(ReplayMismatch, match=r"^env copy 0 \(episode 0, 1 env calls replayed from its reset seed\): "
                                             r"ended on other observations"):
        VectorCollector(make, 2, seed=3).load_state_dict(state)
    for broken, message in [
        ({**one.state_dict(), "seed": 4}, r"^collector.seed: the state has 4, this collector 3"),
        ({**one.state_dict(), "copies": []}, r"^collector.copies: 0 copies, expected 2"),
        ({**one.state_dict(), "rng": {"bit_generator": "PCG64"}}, r"^collector.rng.has_uint32: missing"),
        ({**one.state_dict(), "num_env_steps": -1}, r"^collector.num_env_steps: -1 is negative"),
        ({**one.state_dict(), "num_env_steps": True}, r"^collector.num_env_steps: expected int, got bool"),
        ("junk", r"^collector: expected a dict, got str"),
    ]:
        with pytest.raises(CheckpointError, match=message):
            VectorCollector(make, 2, seed=3).load_state_dict(broken)
    bad = one.state_dict()
    bad["copies"][1]["selected"][1] = np.array(["x"])
    with pytest.raises(CheckpointError, match=r"^collector.copies\[1\].selected.1: dtype <U1 is not numeric"):
        VectorCollector(make, 2, seed=3).load_state_dict(bad)
