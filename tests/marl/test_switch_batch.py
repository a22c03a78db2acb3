"""The batched switch riddle equals the PettingZoo `switch_riddle` env: exactly on fixed schedules, in law on drawn ones."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2_contingency, chisquare

import games
from games.switch_riddle import encode_action, horizon
from marl.ctde.switch_batch import BatchedSwitchRiddle
from marl.errors import MarlError


def _play_pettingzoo(n: int, schedule: np.ndarray, tells: np.ndarray, bits: np.ndarray) -> list[tuple]:
    """Per day: (observations [n, 3], reward, terminated) of the PettingZoo env under these visitor actions."""
    env = games.make("switch_riddle", n=n)
    obs, _ = env.reset(seed=0, options={"visits": schedule.tolist()})
    agents = env.possible_agents
    days = [np.stack([obs[a] for a in agents])]
    out = []
    for day in range(len(schedule)):
        # Non-visitors send random actions too: they must have no effect.
        actions = {a: encode_action(int(tells[day]), int(bits[day])) if i == schedule[day] else (day * 7 + i) % 4
                   for i, a in enumerate(agents)}
        obs, rewards, terms, truncs, _ = env.step(actions)
        assert not any(truncs.values())
        out.append((days[-1], rewards[agents[0]], terms[agents[0]], np.stack([obs[a] for a in agents])))
        days.append(np.stack([obs[a] for a in agents]))
        if terms[agents[0]]:
            break
    return out


@pytest.mark.parametrize("n", [2, 3, 4])
def test_fixed_schedules_and_random_actions_match_the_pettingzoo_env_exactly(n: int) -> None:
    rng = np.random.default_rng(n)
    batch, days = 200, horizon(n)
    schedules = rng.integers(0, n, size=(batch, days))
    # Tell rarely enough that many episodes reach the deadline and all-visited states.
    tells = (rng.random((batch, days)) < 0.15).astype(np.int64)
    bits = rng.integers(0, 2, size=(batch, days))
    env = BatchedSwitchRiddle(n, batch, np.random.default_rng(0))
    obs = env.reset(schedules)
    reference = [_play_pettingzoo(n, schedules[b], tells[b], bits[b]) for b in range(batch)]
    seen_win = seen_loss = seen_deadline = False
    for day in range(days):
        alive = env.alive.copy()
        if not alive.any():
            break
        next_obs, reward, terminated = env.step(tells[:, day], bits[:, day])
        for b in np.flatnonzero(alive):
            ref_obs, ref_reward, ref_term, ref_next = reference[b][day]
            np.testing.assert_array_equal(obs[b], ref_obs)
            assert reward[b] == ref_reward and bool(terminated[b]) == ref_term
            if ref_term:
                np.testing.assert_array_equal(next_obs[b], ref_next)  # [0, 0, (t + 1) / T]
                seen_win |= ref_reward == 1.0
                seen_loss |= ref_reward == -1.0
                seen_deadline |= ref_reward == 0.0
        for b in np.flatnonzero(~alive):
            assert reward[b] == 0.0 and not terminated[b]
        obs = next_obs
    assert not env.alive.any()
    assert seen_win and seen_loss and seen_deadline
    assert [len(r) for r in reference] == env.length.tolist()
    assert env.episode_return.tolist() == [sum(step[1] for step in r) for r in reference]


def _length_return_law(lengths: np.ndarray, returns: np.ndarray, n: int) -> np.ndarray:
    """Counts of every (length, return) outcome, in a fixed order."""
    cells = [(length, r) for length in range(1, horizon(n) + 1) for r in (-1.0, 0.0, 1.0)]
    return np.array([np.sum((lengths == length) & (returns == r)) for length, r in cells])


def test_drawn_schedules_have_the_pettingzoo_law() -> None:
    """Uniform visitors; and under the same random policy both give the same law of (length, return)."""
    n, episodes = 3, 4000
    days = horizon(n)
    env = BatchedSwitchRiddle(n, episodes, np.random.default_rng(1))
    env.reset()
    counts = np.bincount(env.schedule.ravel(), minlength=n)
    assert chisquare(counts).pvalue > 1e-3
    policy_rng = np.random.default_rng(2)
    for _ in range(days):
        if not env.alive.any():
            break
        env.step((policy_rng.random(episodes) < 0.25).astype(np.int64), policy_rng.integers(0, 2, episodes))
    batched = _length_return_law(env.length, env.episode_return, n)

    pz = games.make("switch_riddle", n=n)
    pz_rng = np.random.default_rng(3)
    lengths, returns = [], []
    pz.reset(seed=4)
    for _ in range(episodes):
        pz.reset()
        total, length, done = 0.0, 0, False
        while not done:
            visitor = pz.prisoner_in_room
            action = encode_action(int(pz_rng.random() < 0.25), int(pz_rng.integers(0, 2)))
            _, rewards, terms, _, _ = pz.step({a: action if a == visitor else 0 for a in pz.agents})
            total += rewards[visitor]
            length += 1
            done = terms[visitor]
        lengths.append(length)
        returns.append(total)
    reference = _length_return_law(np.array(lengths), np.array(returns), n)
    table = np.stack([batched, reference])
    table = table[:, table.sum(axis=0) > 0]
    assert chi2_contingency(table).pvalue > 1e-3
    # The law is not degenerate: wins, losses and deadlines all occur.
    assert (batched.reshape(-1, 3).sum(axis=0) > 100).all()


def test_bad_use_is_a_typed_error() -> None:
    env = BatchedSwitchRiddle(3, 2, np.random.default_rng(0))
    with pytest.raises(MarlError, match="visits"):
        env.reset(np.zeros((2, 5), dtype=np.int64))
    env.reset(np.zeros((2, 6), dtype=np.int64))
    env.step(np.ones(2), np.zeros(2))
    with pytest.raises(MarlError, match="reset"):
        env.step(np.ones(2), np.zeros(2))
