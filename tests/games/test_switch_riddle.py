"""DIAL's switch riddle: exact oracle value, dynamics, PettingZoo contract and an optimal n=3 protocol."""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import games
from games.errors import GameError, GameOptionError, PolicyError
from games.switch_riddle import (
    NONE,
    TELL,
    SwitchRiddleEnv,
    decode_action,
    encode_action,
    horizon,
    oracle_value,
)

# --- the oracle value --------------------------------------------------------------------------


def test_oracle_value_matches_dial_figures():
    assert round(oracle_value(3), 4) == 0.7407
    assert round(oracle_value(4), 4) == 0.7806
    # Closed forms by inclusion-exclusion: 1 - 3(2/3)^6 + 3(1/3)^6 = 540/729; n = 2 has 2 days.
    assert oracle_value(3) == pytest.approx(540 / 729, abs=1e-15)
    assert oracle_value(2) == pytest.approx(0.5, abs=1e-15)


@pytest.mark.parametrize("n", [3, 4, 6])
def test_oracle_value_matches_inclusion_exclusion(n):
    days = 4 * n - 6
    exact = sum(Fraction((-1) ** j * _binomial(n, j)) * Fraction(n - j, n) ** days for j in range(n + 1))
    assert oracle_value(n) == pytest.approx(float(exact), abs=1e-15)


def _binomial(n: int, k: int) -> int:
    out = 1
    for i in range(k):
        out = out * (n - i) // (i + 1)
    return out


def test_oracle_value_by_brute_force_enumeration_n3():
    sequences = list(itertools.product(range(3), repeat=horizon(3)))
    assert len(sequences) == 3**6
    complete = sum(len(set(seq)) == 3 for seq in sequences)
    assert complete == 540
    assert oracle_value(3) == pytest.approx(complete / len(sequences), abs=1e-15)


def test_oracle_value_by_brute_force_enumeration_n4():
    # All 4^10 schedules as a (1048576, 10) array: digit d of the row index in base 4.
    index = np.arange(4**10, dtype=np.int64)
    digits = (index[:, None] // 4 ** np.arange(10)) % 4
    seen_all = np.all([(digits == p).any(axis=1) for p in range(4)], axis=0)
    assert oracle_value(4) == pytest.approx(seen_all.mean(), abs=1e-15)


@pytest.mark.parametrize("bad", [1, 0, -3, 101, 2.5, "3", True, None])
def test_bad_prisoner_counts_raise_game_option_error(bad):
    with pytest.raises(GameOptionError):
        SwitchRiddleEnv(n=bad)
    with pytest.raises(GameOptionError):
        oracle_value(bad)


def test_registry_builds_and_validates():
    env = games.make("switch_riddle", n=4)
    assert isinstance(env, SwitchRiddleEnv)
    assert env.possible_agents == [f"prisoner_{i}" for i in range(4)]
    assert env.horizon == 10
    assert games.spec("switch_riddle").players(n=5) == 5
    with pytest.raises(GameOptionError):
        games.make("switch_riddle", n=1)
    with pytest.raises(GameOptionError):
        games.make("switch_riddle?n=1")


# --- actions and dynamics -----------------------------------------------------------------------


def test_action_encoding_round_trips():
    assert [decode_action(a) for a in range(4)] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    for tell in (NONE, TELL):
        for message in (0, 1):
            assert decode_action(encode_action(tell, message)) == (tell, message)
    for bad in (4, -1, 1.0, True, "1"):
        with pytest.raises(PolicyError):
            decode_action(bad)
    with pytest.raises(PolicyError):
        encode_action(2, 0)


def _step_all(env, action_of_visitor, others=encode_action(TELL, 1)):
    # Outsiders always "tell": that must have no effect at all.
    visitor = env.prisoner_in_room
    actions = {agent: others for agent in env.agents}
    actions[visitor] = action_of_visitor
    return env.step(actions)


def test_observations_show_room_bit_and_day():
    env = SwitchRiddleEnv(n=3)
    obs, infos = env.reset(options={"visits": [1, 2, 2, 0, 1, 0]})
    assert set(obs) == set(env.possible_agents) and set(infos) == set(env.possible_agents)
    np.testing.assert_array_equal(obs["prisoner_1"], np.array([1, 0, 0], np.float32))
    np.testing.assert_array_equal(obs["prisoner_0"], np.array([0, 0, 0], np.float32))
    assert obs["prisoner_0"].dtype == np.float32
    assert env.observation_space("prisoner_0").contains(obs["prisoner_0"])

    # Day 0's visitor leaves the bit on: only day 1's visitor sees it.
    obs, rewards, terms, truncs, _ = _step_all(env, encode_action(NONE, 1))
    np.testing.assert_allclose(obs["prisoner_2"], [1, 1, 1 / 6])
    np.testing.assert_allclose(obs["prisoner_1"], [0, 0, 1 / 6])
    np.testing.assert_allclose(obs["prisoner_0"], [0, 0, 1 / 6])
    assert rewards == dict.fromkeys(env.possible_agents, 0.0)
    assert not any(terms.values()) and not any(truncs.values())

    # The next visitor (the same prisoner) clears it; day 2's visitor then sees 0.
    obs, *_ = _step_all(env, encode_action(NONE, 0))
    np.testing.assert_allclose(obs["prisoner_2"], [1, 0, 2 / 6])
    assert env.visited.tolist() == [False, True, True]
    assert env.day == 2


def test_correct_tell_terminates_with_shared_plus_one():
    env = SwitchRiddleEnv(n=3)
    env.reset(options={"visits": [0, 1, 2, 2, 2, 2]})
    _step_all(env, encode_action(NONE, 0))
    _step_all(env, encode_action(NONE, 0))
    assert env.all_visited
    obs, rewards, terms, truncs, _ = _step_all(env, encode_action(TELL, 0))
    assert rewards == dict.fromkeys(env.possible_agents, 1.0)
    assert terms == dict.fromkeys(env.possible_agents, True)
    assert truncs == dict.fromkeys(env.possible_agents, False)
    assert env.agents == []
    np.testing.assert_allclose(obs["prisoner_0"], [0, 0, 3 / 6])
    with pytest.raises(GameError):
        env.step({})


def test_wrong_tell_terminates_with_shared_minus_one():
    env = SwitchRiddleEnv(n=3)
    env.reset(options={"visits": [0, 1, 1, 0, 1, 0]})
    _step_all(env, encode_action(NONE, 1))
    _, rewards, terms, truncs, _ = _step_all(env, encode_action(TELL, 1))
    assert rewards == dict.fromkeys(env.possible_agents, -1.0)
    assert all(terms.values()) and not any(truncs.values())


def test_deadline_is_a_termination_with_zero_reward():
    env = SwitchRiddleEnv(n=3)
    env.reset(options={"visits": [0, 1, 2, 0, 1, 2]})
    for day in range(6):
        obs, rewards, terms, truncs, _ = _step_all(env, encode_action(NONE, 1))
        assert rewards == dict.fromkeys(env.possible_agents, 0.0)
        assert not any(truncs.values())
        assert all(terms.values()) == (day == 5)
    assert env.agents == []
    np.testing.assert_array_equal(obs["prisoner_1"], np.array([0, 0, 1], np.float32))


def test_telling_on_the_last_day_is_a_termination_not_a_truncation():
    env = SwitchRiddleEnv(n=2)
    env.reset(options={"visits": [0, 1]})
    _step_all(env, encode_action(NONE, 0))
    _, rewards, terms, truncs, _ = _step_all(env, encode_action(TELL, 0))
    assert rewards["prisoner_0"] == 1.0 and all(terms.values()) and not any(truncs.values())


def test_state_is_visitor_visited_bit_day():
    env = SwitchRiddleEnv(n=3)
    env.reset(options={"visits": [2, 0, 0, 0, 0, 0]})
    np.testing.assert_allclose(env.state(), [0, 0, 1, 0, 0, 1, 0, 0])
    _step_all(env, encode_action(NONE, 1))
    np.testing.assert_allclose(env.state(), [1, 0, 0, 1, 0, 1, 1, 1 / 6])
    assert env.state_space.contains(env.state())


def test_bad_actions_and_visits_raise_typed_errors():
    env = SwitchRiddleEnv(n=3)
    with pytest.raises(GameError):
        env.step({})
    env.reset(options={"visits": [0, 1, 2, 0, 1, 2]})
    with pytest.raises(PolicyError):
        env.step({"prisoner_1": 0, "prisoner_2": 0})  # the visitor's action is missing
    with pytest.raises(PolicyError):
        env.step({"prisoner_0": 4})
    with pytest.raises(PolicyError):
        env.step({"prisoner_0": 0, "prisoner_9": 0})
    with pytest.raises(PolicyError):
        env.action_space("prisoner_3")
    for visits in ([0, 1, 2], [0, 1, 2, 0, 1, 3], [0.0] * 6, [0, 1, 2, 0, 1, -1]):
        with pytest.raises(GameOptionError):
            env.reset(options={"visits": visits})
    # A rejected step changed nothing: the episode still runs from day 0.
    env.reset(options={"visits": [0, 1, 2, 0, 1, 2]})
    assert env.day == 0 and env.prisoner_in_room == "prisoner_0"


# --- seeding ------------------------------------------------------------------------------------


def test_schedule_is_documented_draw_from_seeded_generator():
    env = SwitchRiddleEnv(n=4)
    env.reset(seed=123)
    expected = np.random.default_rng(123).integers(0, 4, size=10)
    np.testing.assert_array_equal(env.schedule, expected)
    # Without a seed the same generator continues.
    rng = np.random.default_rng(123)
    rng.integers(0, 4, size=10)
    env.reset()
    np.testing.assert_array_equal(env.schedule, rng.integers(0, 4, size=10))


def test_visitors_are_uniform_over_prisoners():
    env = SwitchRiddleEnv(n=4)
    env.reset(seed=5)
    counts = np.zeros(4)
    for _ in range(3000):
        env.reset()
        counts += np.bincount(env.schedule, minlength=4)
    share = counts / counts.sum()
    # 30,000 draws: the standard error of a share is about 0.0025.
    np.testing.assert_allclose(share, 0.25, atol=0.01)


def test_same_seed_same_episode_different_seed_different_schedule():
    def trace(seed):
        env = SwitchRiddleEnv(n=4)
        env.reset(seed=seed)
        for agent in env.possible_agents:
            env.action_space(agent).seed(seed)
        out = []
        while env.agents:
            actions = {agent: int(env.action_space(agent).sample()) for agent in env.agents}
            obs, rewards, *_ = env.step(actions)
            out.append((np.stack([obs[a] for a in sorted(obs)]).tolist(), rewards["prisoner_0"]))
        return out

    assert trace(7) == trace(7)
    schedules = set()
    for seed in range(10):
        env = SwitchRiddleEnv(n=4)
        env.reset(seed=seed)
        schedules.add(tuple(env.schedule))
    assert len(schedules) == 10


@pytest.mark.parametrize("n", [2, 3, 4])
def test_pettingzoo_parallel_api_and_seed(n):
    parallel_api_test(SwitchRiddleEnv(n=n), num_cycles=60)
    parallel_seed_test(lambda: SwitchRiddleEnv(n=n), num_cycles=60)


# --- an optimal scripted protocol for n = 3 -----------------------------------------------------


class OneBitProtocol:
    """A scripted protocol that is optimal for n = 2 and n = 3.

    The bit sent to day t means "at least two different prisoners visited on days 0 .. t-1".
    Its sender can compute it: if it received 1, it passes 1 on; if it received 0, days
    0 .. t-2 were all one prisoner, and that prisoner was someone else exactly when today is the
    sender's first visit (and not day 0). A prisoner on its first visit who receives 1 knows that
    the two *others* have visited, so for n = 3 it tells; for n = 2 a first visit after day 0
    already proves that the other prisoner came. Whoever completes the set is therefore always
    the one who tells, on that very day, and no one ever tells wrongly: the return is 1 exactly
    when all have visited within the horizon, which is the oracle value.
    """

    def __init__(self, env: SwitchRiddleEnv) -> None:
        self.n = env.n
        self.horizon = env.horizon
        self.been_in_room = dict.fromkeys(env.possible_agents, False)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, int]:
        """Actions of all prisoners for today's observations."""
        actions = {}
        for agent, (in_room, bit, day_fraction) in observations.items():
            if not in_room:
                actions[agent] = encode_action(NONE, 0)
                continue
            day = round(float(day_fraction) * self.horizon)
            first_visit = not self.been_in_room[agent]
            self.been_in_room[agent] = True
            knows_all = first_visit and (bit == 1 if self.n == 3 else day > 0)
            if knows_all:
                actions[agent] = encode_action(TELL, 0)
            elif first_visit:
                actions[agent] = encode_action(NONE, int(day > 0))
            else:
                actions[agent] = encode_action(NONE, int(bit))
        return actions


def _play(env: SwitchRiddleEnv, **reset_kwargs) -> float:
    obs, _ = env.reset(**reset_kwargs)
    protocol = OneBitProtocol(env)
    total = 0.0
    while env.agents:
        obs, rewards, *_ = env.step(protocol.act(obs))
        total += rewards["prisoner_0"]
    return total


@pytest.mark.parametrize("n", [2, 3])
def test_protocol_succeeds_on_exactly_the_complete_schedules(n):
    env = SwitchRiddleEnv(n=n)
    returns = []
    for visits in itertools.product(range(n), repeat=env.horizon):
        value = _play(env, options={"visits": list(visits)})
        assert value == (1.0 if len(set(visits)) == n else 0.0), visits
        returns.append(value)
    assert np.mean(returns) == pytest.approx(oracle_value(n), abs=1e-12)


def test_protocol_mean_reward_over_10000_seeded_episodes_is_the_oracle_value():
    env = SwitchRiddleEnv(n=3)
    env.reset(seed=2016)
    returns = np.array([_play(env) for _ in range(10_000)])
    assert set(np.unique(returns)) <= {0.0, 1.0}  # never a wrong tell
    assert abs(returns.mean() - oracle_value(3)) < 0.02
    # A protocol that never tells would score 0 and one that tells blindly on the last day
    # about 2 * 0.7407 - 1 = 0.48; both are far outside the tolerance.
    assert returns.mean() > 0.72
