"""Tiny partially observed tasks that only a policy with memory solves, for the recurrent learners' tests."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from marl.collector import VectorCollector

AGENT = "agent_0"


class CueRecall(ParallelEnv):
    """Step 0 shows a cue (one of two, one-hot); step 1 shows a blank query; reward 1 for naming the cue, then the end.

    A feed-forward policy sees the same query whatever the cue, so it can expect at most 0.5.
    """

    metadata = {"name": "cue_recall"}

    def __init__(self) -> None:
        self.possible_agents = [AGENT]
        self.agents: list[str] = []
        self._observation_space = spaces.Box(0.0, 1.0, (3,), np.float32)
        self._action_space = spaces.Discrete(2)

    def observation_space(self, agent):
        return self._observation_space

    def action_space(self, agent):
        return self._action_space

    def reset(self, seed=None, options=None):
        self.cue = int(np.random.default_rng(seed).integers(2))
        self.t = 0
        self.agents = [AGENT]
        return {AGENT: np.eye(3, dtype=np.float32)[self.cue]}, {AGENT: {}}

    def step(self, actions):
        query = {AGENT: np.eye(3, dtype=np.float32)[2]}
        if self.t == 0:
            self.t = 1
            return query, {AGENT: 0.0}, {AGENT: False}, {AGENT: False}, {AGENT: {}}
        self.agents = []
        reward = 1.0 if int(actions[AGENT]) == self.cue else 0.0
        return query, {AGENT: reward}, {AGENT: True}, {AGENT: False}, {AGENT: {}}


def greedy_cue_return(learner, episodes: int = 200) -> float:
    """The mean return of `learner`'s greedy policy over `episodes` fixed CueRecall episodes."""
    collector = VectorCollector(CueRecall, 8, seed=123)
    collector.collect_episodes({AGENT: learner.policy(explore=False)}, episodes)
    return float(np.mean(collector.episode_stats().returns[AGENT]))


def train_on_cues(learner, iterations: int, copies: int = 4, steps: int = 1) -> None:
    """`iterations` rounds of `steps` lockstep steps on `copies` CueRecall copies, each observed and then updated on."""
    collector = VectorCollector(CueRecall, copies, seed=0)
    for _ in range(iterations):
        learner.observe(collector.collect({AGENT: learner.policy(explore=True)}, steps)[AGENT])
        learner.update()
