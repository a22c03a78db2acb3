"""h-DQN (marl.hierarchy.hdqn): the two levels' transitions, the policy's memory, config errors, learning and exact resume."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from games.mazes import FOUR_ROOMS_HALLWAYS, maze_game
from marl.core import GameHandle
from marl.envs import game_handle
from marl.errors import ConfigError
from marl.hierarchy.hdqn import HDQN, SEGMENT, HDQNConfig, HIROConfig

FOUR_ROOMS = "markov/four_rooms"
WIDTH = 13
SUBGOALS = [r * WIDTH + c for r, c in FOUR_ROOMS_HALLWAYS] + [11 * WIDTH + 11]


def _trainer(seed: int = 0, **overrides) -> HDQN:
    return HDQN(HDQNConfig(subgoals=list(SUBGOALS), **overrides), game_handle(FOUR_ROOMS), seed)


def test_the_levels_receive_the_episode_as_the_docstring_says():
    trainer = _trainer(seed=3, option_steps=6)
    meta_rows, controller_rows, relabelled = [], [], []
    trainer.meta.observe = meta_rows.append
    trainer.controller.observe = controller_rows.append
    trainer.controller.observe_relabeled = relabelled.append
    total, length, reached = trainer._episode([3, 0, 0], learn=True, explore=True)
    assert length == 100 and total == 0.0  # a random walk almost never arrives in 100 steps
    assert len(controller_rows) == length and len(relabelled) == length
    k = len(SUBGOALS)
    states = [int(np.argmax(row.obs[0][:169])) for row in controller_rows]
    next_states = [int(np.argmax(row.next_obs[0][:169])) for row in controller_rows]
    goals = [int(np.argmax(row.obs[0][169:])) for row in controller_rows]
    assert states[1:] == next_states[:-1]
    hits = [next_states[t] == SUBGOALS[goals[t]] for t in range(length)]
    assert [float(row.rewards[0]) for row in controller_rows] == [1.0 if h else 0.0 for h in hits]
    assert [bool(row.terminated[0]) for row in controller_rows] == hits
    assert sum(hits) == reached
    # Options: a new one starts after a hit or 6 steps; the meta row of each spans it.
    starts = [0]
    for t in range(1, length):
        if hits[t - 1] or t - starts[-1] >= 6:
            starts.append(t)
    assert len(meta_rows) == len(starts)
    for row, start, end in zip(meta_rows, starts, starts[1:] + [length]):
        assert int(np.argmax(row.obs[0])) == states[start] and int(row.actions[0]) == goals[start]
        assert int(np.argmax(row.next_obs[0])) == next_states[end - 1]
        assert set(goals[start:end]) == {goals[start]} and SUBGOALS[goals[start]] != states[start]
        assert float(row.rewards[0]) == 0.0
    assert bool(meta_rows[-1].truncated[0]) and not bool(meta_rows[-1].terminated[0])
    # Every step relabelled for the k - 1 other subgoals, rewarded where its next state is that one.
    for t, rows in enumerate(relabelled):
        others = [j for j in range(k) if j != goals[t]]
        assert [int(np.argmax(x[169:])) for x in rows.obs] == others
        assert rows.rewards.tolist() == [1.0 if next_states[t] == SUBGOALS[j] else 0.0 for j in others]
        assert (rows.actions == controller_rows[t].actions[0]).all()


def test_the_policy_keeps_its_subgoal_until_it_ends():
    trainer = _trainer()
    policy = trainer.policy(explore=True)
    rng = np.random.default_rng(0)
    start = np.zeros(169, dtype=np.float32)
    start[SUBGOALS[0]] = 1.0  # standing on the first hallway: it is never chosen
    assert all(policy.choose(start, rng) != 0 for _ in range(50))
    elsewhere = np.zeros(169, dtype=np.float32)
    elsewhere[14] = 1.0
    _, memories = policy.act_recurrent(elsewhere[None], None, [(2, 3)], rng=rng)
    assert memories == [(2, 4)]
    _, memories = policy.act_recurrent(elsewhere[None], None, [(2, 20)], rng=rng)  # out of steps: a new subgoal
    assert memories[0][1] == 1
    _, memories = policy.act_recurrent(start[None], None, [(0, 3)], rng=rng)  # reached: a new one, not 0
    assert memories[0][0] != 0 and memories[0][1] == 1


@pytest.mark.parametrize(
    "settings, game, message",
    [
        ({"subgoals": []}, FOUR_ROOMS, "subgoals: a non-empty list of state indices"),
        ({"subgoals": [3, 3]}, FOUR_ROOMS, "subgoals: a state is listed twice"),
        ({"subgoals": [True]}, FOUR_ROOMS, "subgoals: a non-empty list"),
        ({"subgoals": [169]}, FOUR_ROOMS, "subgoals: state 169 is not one of the game's 169 states"),
        ({"subgoals": [1], "meta": {"gama": 0.9}}, FOUR_ROOMS, "train.trainer_config.meta.gama: unknown key"),
        ({"subgoals": [1]}, "markov/soccer", "hdqn trains the one agent of a single-agent game"),
        ({"subgoals": [1]}, "gym/Pendulum-v1", "hdqn needs Discrete actions"),
    ],
)
def test_config_errors_name_the_key(settings, game, message):
    with pytest.raises(ConfigError, match=message):
        HDQN(HDQNConfig(**settings), game_handle(game), 0)


TWO_ROOMS = ("#######", "#S.#..#", "#..#..#", "#.....#", "#..#.G#", "#######")  # door (3, 3), goal (4, 5): 7 steps


def _two_rooms_trainer(seed: int) -> HDQN:
    game = maze_game(TWO_ROOMS)
    env = game.parallel_env(max_steps=30)
    handle = GameHandle("test/two_rooms", {}, lambda: game.parallel_env(max_steps=30), tuple(env.possible_agents),
                        {a: env.observation_space(a) for a in env.possible_agents},
                        {a: env.action_space(a) for a in env.possible_agents}, "cooperative")
    config = HDQNConfig(subgoals=[3 * 7 + 3, 4 * 7 + 5], option_steps=10, steps_per_train_step=300,
                        meta={"learning_starts": 50, "epsilon_decay_steps": 300},
                        controller={"learning_starts": 200, "epsilon_decay_steps": 2_000})
    return HDQN(config, handle, seed)


def test_hdqn_learns_two_rooms_and_resumes_exactly():
    trainer = _two_rooms_trainer(seed=0)
    assert trainer.evaluate(1, 0)["eval/mean_return"] == 0.0  # untrained: the greedy pair never arrives
    first = np.mean(trainer.train_step(10**9).returns["agent_0"])  # mostly random: few episodes arrive
    greedy_lengths = []
    while trainer.env_steps < 3_000:
        last = np.mean(trainer.train_step(10**9).returns["agent_0"])
        greedy_lengths.append(trainer.evaluate(1, 0)["eval/mean_length"])
    # The exploring pair (epsilon 0.1 below, 0.05 above) arrives in half the episodes or more, and the
    # greedy pair has walked the 7-step shortest path (greedy Q-values still move: a wall bump can
    # look best for a while, so not at every check).
    assert first <= 0.2 and last >= 0.5
    assert 7.0 in greedy_lengths
    # A copy restored from the state dict continues exactly as the original does.
    copy = _two_rooms_trainer(seed=0)
    copy.load_state_dict(trainer.state_dict())
    assert copy.train_step(300).returns == trainer.train_step(300).returns
    assert copy.evaluate(1, 5) == trainer.evaluate(1, 5)


def test_hiro_holds_subgoals_and_corrects_replayed_ones():
    trainer = HDQN(HIROConfig(subgoals=list(SUBGOALS), option_steps=8), game_handle(FOUR_ROOMS), 1)
    meta_rows = []
    observe = trainer.meta.observe
    trainer.meta.observe = lambda rows: (meta_rows.append(rows), observe(rows))
    _, length, _ = trainer._episode([1, 0, 0], learn=True, explore=True)
    # Held for 8 steps whatever happens: 100 steps make 13 options (the last one 4 steps long).
    assert [len(trainer.segments[int(r.info[SEGMENT][0])][0]) for r in meta_rows] == [8] * 12 + [4]
    # The correction, with a linear controller whose greedy action for subgoal j is j mod 4: an option
    # replayed with subgoal 0 whose actions were all 3 comes back with subgoal 3 (5 of 5 steps greedy
    # for it, 0 for every other); one stored with 3 keeps it. Actions 0, 1, 2, 3, 0 are greedy at 2 steps
    # for subgoals 0 and 4 and at 1 for the rest: stored with 1 they come back with 0 (the first
    # best), stored with 4 they keep 4 (a best one already).
    linear = HDQN(HIROConfig(subgoals=list(SUBGOALS), option_steps=8, controller={"hidden_sizes": []}),
                  game_handle(FOUR_ROOMS), 1)
    layer = [m for m in linear.controller.online.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()
        for j in range(5):
            layer.weight[j % 4, 169 + j] = 1.0
    states = np.asarray([14, 15, 16, 27, 28], dtype=np.int64)
    linear.segments[7] = (states, np.full(5, 3, dtype=np.int64))
    linear.segments[8] = (states, np.asarray([0, 1, 2, 3, 0], dtype=np.int64))
    row = meta_rows[0]
    for stored, segment, expected in ((0, 7, 3), (3, 7, 3), (1, 8, 0), (4, 8, 4)):
        batch = dataclasses.replace(row, actions=np.asarray([stored]), info={SEGMENT: np.asarray([segment])})
        assert linear._correct(batch).actions.tolist() == [expected]
    assert linear.relabelled == [2, 4]
    # The segments travel with the state dict, so a resumed run corrects as the original does.
    copy = HDQN(HIROConfig(subgoals=list(SUBGOALS), option_steps=8), game_handle(FOUR_ROOMS), 1)
    copy.load_state_dict(trainer.state_dict())
    assert copy.segments.keys() == trainer.segments.keys()
    assert all(np.array_equal(copy.segments[k][1], trainer.segments[k][1]) for k in trainer.segments)
    assert copy.train_step(300).returns == trainer.train_step(300).returns
